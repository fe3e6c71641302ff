//! OpenCV `Mat` views over pixels that live elsewhere (a shared-memory sample), and the ArUco
//! dictionaries.
//!
//! The views borrow the bytes, so the borrow checker keeps a sample from being sent or
//! released while OpenCV still looks at it. OpenCV silently reallocates a destination whose
//! size or type differs from its output; [`still_views`] is the check to make after every call
//! that writes into a view.

use std::mem::MaybeUninit;

use opencv::boxed_ref::{BoxedRef, BoxedRefMut};
use opencv::core::{CV_8UC1, CV_8UC3, Mat, MatTraitConst, Ptr};

use crate::markers::ArucoDictionary;
use ipc_types::PixelFormat;

/// A view cannot be made over these bytes.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    /// The bytes are fewer than the geometry needs.
    #[error(
        "{width}x{height} pixels of {bpp} bytes with a stride of {stride} need {needed} bytes, got {len}"
    )]
    TooShort {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// Bytes per pixel.
        bpp: usize,
        /// Row stride, bytes.
        stride: usize,
        /// Bytes needed.
        needed: usize,
        /// Bytes given.
        len: usize,
    },
    /// OpenCV refused.
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// The OpenCV type of a pixel format.
pub fn cv_type(format: PixelFormat) -> i32 {
    match format {
        PixelFormat::Gray8 => CV_8UC1,
        PixelFormat::Bgr8 => CV_8UC3,
    }
}

fn check(
    width: u32,
    height: u32,
    format: PixelFormat,
    stride: usize,
    len: usize,
) -> Result<(), ViewError> {
    let bpp = format.bytes_per_pixel();
    let row = width as usize * bpp;
    let needed = if height == 0 {
        0
    } else {
        stride * (height as usize - 1) + row
    };
    if stride < row || len < needed || width == 0 || height == 0 {
        return Err(ViewError::TooShort {
            width,
            height,
            bpp,
            stride,
            needed,
            len,
        });
    }
    Ok(())
}

/// A read-only `Mat` over `bytes`.
pub fn view<'a>(
    bytes: &'a [u8],
    width: u32,
    height: u32,
    format: PixelFormat,
    stride: usize,
) -> Result<BoxedRef<'a, Mat>, ViewError> {
    check(width, height, format, stride, bytes.len())?;
    // SAFETY: the geometry was checked against `bytes`, whose borrow the returned view keeps;
    // OpenCV only reads through a const Mat.
    let mat = unsafe {
        Mat::new_rows_cols_with_data_unsafe(
            height as i32,
            width as i32,
            cv_type(format),
            bytes.as_ptr().cast_mut().cast(),
            stride,
        )
    }?;
    Ok(BoxedRef::from(mat))
}

/// A writable `Mat` over `bytes`.
pub fn view_mut<'a>(
    bytes: &'a mut [u8],
    width: u32,
    height: u32,
    format: PixelFormat,
    stride: usize,
) -> Result<BoxedRefMut<'a, Mat>, ViewError> {
    check(width, height, format, stride, bytes.len())?;
    // SAFETY: the geometry was checked against `bytes`, whose exclusive borrow the returned
    // view keeps for as long as it lives.
    unsafe { view_over(bytes.as_mut_ptr(), width, height, format, stride) }
}

/// A writable `Mat` over memory not yet initialised (a shared-memory loan), formed without a
/// Rust reference to uninitialised bytes. The caller may treat `bytes` as initialised only
/// after every byte was written through the view.
pub fn view_uninit_mut<'a>(
    bytes: &'a mut [MaybeUninit<u8>],
    width: u32,
    height: u32,
    format: PixelFormat,
    stride: usize,
) -> Result<BoxedRefMut<'a, Mat>, ViewError> {
    check(width, height, format, stride, bytes.len())?;
    // SAFETY: as in `view_mut`; MaybeUninit<u8> has u8's layout, and OpenCV only writes
    // through the pointer before anyone reads.
    unsafe {
        view_over(
            bytes.as_mut_ptr().cast::<u8>(),
            width,
            height,
            format,
            stride,
        )
    }
}

/// A `Mat` over `data`.
///
/// # Safety
/// `data` must be valid for writes of the checked geometry for `'a`, and not be accessed
/// otherwise while the view lives.
unsafe fn view_over<'a>(
    data: *mut u8,
    width: u32,
    height: u32,
    format: PixelFormat,
    stride: usize,
) -> Result<BoxedRefMut<'a, Mat>, ViewError> {
    // SAFETY: by this function's contract.
    let mat = unsafe {
        Mat::new_rows_cols_with_data_unsafe(
            height as i32,
            width as i32,
            cv_type(format),
            data.cast(),
            stride,
        )
    }?;
    Ok(BoxedRefMut::from(mat))
}

/// True when `mat` still shows the memory at `data` with the given geometry: OpenCV writes in
/// place only when the destination already has its output's size and type, and reallocates
/// silently otherwise.
pub fn still_views(
    mat: &impl MatTraitConst,
    data: *const u8,
    width: u32,
    height: u32,
    format: PixelFormat,
) -> bool {
    std::ptr::eq(mat.data(), data)
        && mat.cols() == width as i32
        && mat.rows() == height as i32
        && mat.typ() == cv_type(format)
}

/// OpenCV's predefined dictionary.
pub fn dictionary(dict: ArucoDictionary) -> opencv::Result<Ptr<opencv::aruco::Dictionary>> {
    // ArucoDictionary lists OpenCV's PREDEFINED_DICTIONARY_NAME in its order.
    opencv::aruco::get_predefined_dictionary_i32(dict as i32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::prelude::*;

    #[test]
    fn views_share_memory_and_check_sizes() {
        let mut bytes = vec![0u8; 8 * 4];
        let ptr = bytes.as_ptr();
        {
            let mut m = view_mut(&mut bytes, 6, 4, PixelFormat::Gray8, 8).expect("view");
            m.set_to_def(&opencv::core::Scalar::all(7.0))
                .expect("set_to");
            assert!(still_views(&m, ptr, 6, 4, PixelFormat::Gray8));
        }
        // Row padding is left alone, pixels are written in place.
        assert_eq!(&bytes[0..8], &[7, 7, 7, 7, 7, 7, 0, 0]);
        assert!(view(&bytes, 6, 5, PixelFormat::Gray8, 8).is_err());
        assert!(view(&bytes, 3, 4, PixelFormat::Bgr8, 8).is_err());
        assert!(view(&bytes, 2, 4, PixelFormat::Bgr8, 8).is_ok());
    }

    #[test]
    fn dictionaries_match_opencv() {
        for d in ArucoDictionary::ALL {
            let dict = dictionary(d).expect("dictionary");
            assert_eq!(dict.bytes_list().rows(), d.size() as i32, "{}", d.name());
            assert_eq!(dict.marker_size(), d.bits() as i32, "{}", d.name());
        }
    }
}
