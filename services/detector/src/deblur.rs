//! Undoing a known motion blur before detection.
//!
//! A marker that moves during the exposure is smeared along its image motion: each pixel is the
//! mean of the sharp image over a straight segment (the smear), a convolution with a line
//! kernel. Once the smear is longer than a cell of the marker (12–16 px at 0.6–1 m), its black
//! border blends into the white margin and OpenCV's contours no longer close. Knowing the
//! smear (the track's image velocity × the exposure), the region is restored by Wiener
//! deconvolution, `F̂ = G · H* / (|H|² + K)` (G the blurred region's spectrum, H the line
//! kernel's, K the noise-to-signal ratio that keeps the kernel's spectral zeros from
//! amplifying noise), and searched again. The region's borders are tapered to its mean first so
//! the DFT's wrap-around does not ring.

use opencv::core::{self, Mat, Scalar, Vec2f};
use opencv::prelude::*;

/// The restoration's buffers, kept by the caller so that a region of a size seen before
/// allocates nothing new.
#[derive(Default)]
pub struct DeblurScratch {
    work: Mat,
    spectrum: Mat,
    kernel: Mat,
    kernel_spectrum: Mat,
}

/// Restores `gray` (8-bit, one channel; any region of a frame) blurred along `smear_px`
/// (the image displacement over the exposure, pixels) into `out` (8-bit, same size), with
/// noise-to-signal ratio `nsr`.
pub fn wiener_deblur(
    gray: &impl MatTraitConst,
    smear_px: (f64, f64),
    nsr: f64,
    scratch: &mut DeblurScratch,
    out: &mut Mat,
) -> opencv::Result<()> {
    let (w, h) = (gray.cols(), gray.rows());
    let DeblurScratch {
        work,
        spectrum,
        kernel,
        kernel_spectrum,
    } = scratch;
    gray.convert_to(work, core::CV_32F, 1.0, 0.0)?;
    taper(work, smear_px)?;
    // The line kernel, centred on pixel (0, 0) with wrap-around, splatted bilinearly from
    // points about a quarter pixel apart.
    if kernel.rows() == h && kernel.cols() == w && kernel.typ() == core::CV_32F {
        kernel.set_to(&Scalar::all(0.0), &core::no_array())?;
    } else {
        *kernel = Mat::new_rows_cols_with_default(h, w, core::CV_32F, Scalar::all(0.0))?;
    }
    let length = smear_px.0.hypot(smear_px.1);
    let n = ((4.0 * length).ceil() as usize).max(1);
    let weight = 1.0 / n as f32;
    for i in 0..n {
        let s = if n == 1 {
            0.0
        } else {
            i as f64 / (n - 1) as f64 - 0.5
        };
        let (x, y) = (s * smear_px.0, s * smear_px.1);
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
        for (dx, dy, wgt) in [
            (0, 0, (1.0 - fx) * (1.0 - fy)),
            (1, 0, fx * (1.0 - fy)),
            (0, 1, (1.0 - fx) * fy),
            (1, 1, fx * fy),
        ] {
            let col = (x0 as i32 + dx).rem_euclid(w);
            let row = (y0 as i32 + dy).rem_euclid(h);
            *kernel.at_2d_mut::<f32>(row, col)? += weight * wgt;
        }
    }
    core::dft(work, spectrum, core::DFT_COMPLEX_OUTPUT, 0)?;
    core::dft(kernel, kernel_spectrum, core::DFT_COMPLEX_OUTPUT, 0)?;
    let k = nsr as f32;
    {
        let hs = kernel_spectrum.data_typed::<Vec2f>()?;
        let gs = spectrum.data_typed_mut::<Vec2f>()?;
        for (g, hk) in gs.iter_mut().zip(hs) {
            let (hr, hi) = (hk[0], hk[1]);
            let denom = hr * hr + hi * hi + k;
            // G · conj(H) / (|H|² + K)
            let (gr, gi) = (g[0], g[1]);
            *g = Vec2f::from([(gr * hr + gi * hi) / denom, (gi * hr - gr * hi) / denom]);
        }
    }
    core::dft(
        spectrum,
        work,
        core::DFT_INVERSE | core::DFT_SCALE | core::DFT_REAL_OUTPUT,
        0,
    )?;
    work.convert_to(out, core::CV_8U, 1.0, 0.0)
}

/// Blends the outer `smear`-long band of the region into its mean, so the restored region does
/// not ring at its borders (the DFT treats the region as periodic).
fn taper(work: &mut Mat, smear_px: (f64, f64)) -> opencv::Result<()> {
    let mean = core::mean(work, &core::no_array())?[0] as f32;
    let (w, h) = (work.cols(), work.rows());
    let band_x = (smear_px.0.abs().ceil() as i32 + 2).min(w / 2).max(1);
    let band_y = (smear_px.1.abs().ceil() as i32 + 2).min(h / 2).max(1);
    for row in 0..h {
        let ry = edge_weight(row, h, band_y);
        for col in 0..w {
            let weight = ry * edge_weight(col, w, band_x);
            if weight < 1.0 {
                let v = work.at_2d_mut::<f32>(row, col)?;
                *v = mean + weight * (*v - mean);
            }
        }
    }
    Ok(())
}

/// A raised-cosine ramp from 0 at the border to 1 `band` pixels in.
fn edge_weight(i: i32, n: i32, band: i32) -> f32 {
    let d = i.min(n - 1 - i);
    if d >= band {
        1.0
    } else {
        let t = d as f32 / band as f32;
        0.5 - 0.5 * (std::f32::consts::PI * t).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glide_vision::markers::ArucoDictionary;
    use glide_vision::mats;
    use opencv::core::{Point, Point2f, Rect, Size, Vector};
    use opencv::{aruco, imgproc};

    /// Marker 7's centre in the test image, pixels (its 96-px black square at 152..248).
    const CENTRE: (f32, f32) = (200.0, 150.0);

    /// A 6 × 16 px-cell marker with a one-cell white margin on grey, smeared horizontally over
    /// `smear` (odd) pixels by a centred line kernel.
    fn smeared_marker(smear: i32) -> Mat {
        let dictionary = mats::dictionary(ArucoDictionary::DICT_4X4_50).expect("dictionary");
        let mut marker = Mat::default();
        aruco::draw_marker(&dictionary, 7, 96, &mut marker, 1).expect("marker");
        let mut image =
            Mat::new_rows_cols_with_default(300, 400, core::CV_8UC1, Scalar::all(150.0))
                .expect("image");
        imgproc::rectangle(
            &mut image,
            Rect::new(136, 86, 128, 128),
            Scalar::all(255.0),
            -1,
            imgproc::LINE_8,
            0,
        )
        .expect("margin");
        let mut place = Mat::roi_mut(&mut image, Rect::new(152, 102, 96, 96)).expect("roi");
        marker.copy_to(&mut place).expect("copy");
        let kernel = Mat::new_rows_cols_with_default(
            1,
            smear,
            core::CV_32F,
            Scalar::all(1.0 / f64::from(smear)),
        )
        .expect("kernel");
        let mut smeared = Mat::default();
        imgproc::filter_2d(
            &image,
            &mut smeared,
            -1,
            &kernel,
            Point::new(-1, -1),
            0.0,
            core::BORDER_REPLICATE,
        )
        .expect("smear");
        smeared
    }

    /// Marker 7's centre as OpenCV finds it, if it does.
    fn found_centre(image: &Mat) -> Option<(f32, f32)> {
        let dictionary = mats::dictionary(ArucoDictionary::DICT_4X4_50).expect("dictionary");
        let parameters = aruco::DetectorParameters::create().expect("parameters");
        let mut corners: Vector<Vector<Point2f>> = Vector::new();
        let mut ids: Vector<i32> = Vector::new();
        let mut rejected: Vector<Vector<Point2f>> = Vector::new();
        aruco::detect_markers(
            image,
            &dictionary,
            &mut corners,
            &mut ids,
            &parameters,
            &mut rejected,
        )
        .expect("detect");
        let i = ids.iter().position(|id| id == 7)?;
        let c = corners.get(i).expect("corners");
        let n = c.len() as f32;
        Some((
            c.iter().map(|p| p.x).sum::<f32>() / n,
            c.iter().map(|p| p.y).sum::<f32>() / n,
        ))
    }

    fn restore(image: &Mat, smear_px: (f64, f64)) -> Mat {
        let mut out = Mat::default();
        wiener_deblur(
            image,
            smear_px,
            0.02,
            &mut DeblurScratch::default(),
            &mut out,
        )
        .expect("restore");
        out
    }

    #[test]
    fn a_marker_smeared_past_its_cells_is_found_again_where_it_is_once_restored() {
        let sharp = smeared_marker(1);
        let c = found_centre(&sharp).expect("the sharp marker is found");
        assert!(
            (c.0 - CENTRE.0).abs() < 1.0 && (c.1 - CENTRE.1).abs() < 1.0,
            "{c:?}"
        );
        // 25 px: a hand at 1.3 m/s for 20 ms at 0.75 m, one and a half cells.
        let smeared = smeared_marker(25);
        assert_eq!(
            found_centre(&smeared),
            None,
            "OpenCV finds the smeared marker"
        );
        let restored = restore(&smeared, (25.0, 0.0));
        assert_eq!(restored.size().expect("size"), Size::new(400, 300));
        let c = found_centre(&restored).expect("the restored marker is found");
        assert!(
            (c.0 - CENTRE.0).abs() < 1.5 && (c.1 - CENTRE.1).abs() < 1.5,
            "restored centre {c:?}, truth {CENTRE:?}"
        );
    }

    #[test]
    fn no_smear_leaves_the_region_as_it_is() {
        let sharp = smeared_marker(1);
        let restored = restore(&sharp, (0.0, 0.0));
        let mut diff = Mat::default();
        core::absdiff(&sharp, &restored, &mut diff).expect("diff");
        // Inside the tapered border, within rounding and the Wiener gain 1 / (1 + K).
        let inner = Mat::roi(&diff, Rect::new(10, 10, 380, 280)).expect("inner");
        let mut max = 0.0;
        core::min_max_loc(&inner, None, Some(&mut max), None, None, &core::no_array())
            .expect("max");
        assert!(max <= 6.0, "a sharp region changed by {max} grey levels");
    }
}
