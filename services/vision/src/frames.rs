//! Frames from a video file or from a folder of images (taken in name order), for the camera's
//! `file` source, offline tracking and calibration from recordings.

use std::path::{Path, PathBuf};

use opencv::core::Mat;
use opencv::prelude::*;
use opencv::{imgcodecs, videoio};

/// Frames cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum FrameReadError {
    /// The path does not exist.
    #[error("input {0} does not exist")]
    Missing(PathBuf),
    /// A folder without any image in it.
    #[error(
        "input folder {0} has no images (expected .png, .jpg, .jpeg, .bmp, .tif, .tiff or .pgm files)"
    )]
    NoImages(PathBuf),
    /// OpenCV could not open the video.
    #[error("cannot open video {0}: OpenCV found no backend that reads it")]
    CannotOpenVideo(PathBuf),
    /// A file in the folder is not a readable image.
    #[error("cannot read image {0}")]
    BadImage(PathBuf),
    /// A folder could not be listed.
    #[error("cannot list {path}: {source}")]
    List {
        /// The folder.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// OpenCV failed while reading.
    #[error("reading {path}: OpenCV: {source}")]
    OpenCv {
        /// The input.
        path: PathBuf,
        /// OpenCV's error.
        source: opencv::Error,
    },
}

const IMAGE_EXTENSIONS: [&str; 7] = ["png", "jpg", "jpeg", "bmp", "tif", "tiff", "pgm"];

enum Input {
    Video(videoio::VideoCapture),
    Images { files: Vec<PathBuf>, next: usize },
}

/// Reads frames one after the other.
pub struct FrameReader {
    path: PathBuf,
    input: Input,
    frames_read: u64,
}

impl FrameReader {
    /// Opens a video file or an image folder.
    pub fn open(path: &Path) -> Result<Self, FrameReadError> {
        if !path.exists() {
            return Err(FrameReadError::Missing(path.to_owned()));
        }
        let input = if path.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(path)
                .map_err(|source| FrameReadError::List {
                    path: path.to_owned(),
                    source,
                })?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                        IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str())
                    })
                })
                .collect();
            files.sort();
            if files.is_empty() {
                return Err(FrameReadError::NoImages(path.to_owned()));
            }
            Input::Images { files, next: 0 }
        } else {
            let capture =
                videoio::VideoCapture::from_file(path, videoio::CAP_ANY).map_err(|source| {
                    FrameReadError::OpenCv {
                        path: path.to_owned(),
                        source,
                    }
                })?;
            if !capture.is_opened().unwrap_or(false) {
                return Err(FrameReadError::CannotOpenVideo(path.to_owned()));
            }
            Input::Video(capture)
        };
        Ok(Self {
            path: path.to_owned(),
            input,
            frames_read: 0,
        })
    }

    /// The input's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Frames read so far.
    pub fn frames_read(&self) -> u64 {
        self.frames_read
    }

    /// Reads the next frame into `frame` (BGR, 8 bit; a video decodes in place when `frame`
    /// already has the video's size and type). `Ok(false)` at the end of the input.
    pub fn read(&mut self, frame: &mut Mat) -> Result<bool, FrameReadError> {
        let got = match &mut self.input {
            Input::Video(capture) => {
                capture
                    .read(frame)
                    .map_err(|source| FrameReadError::OpenCv {
                        path: self.path.clone(),
                        source,
                    })?
                    && !frame.empty()
            }
            Input::Images { files, next } => {
                let Some(file) = files.get(*next) else {
                    return Ok(false);
                };
                *next += 1;
                let image = imgcodecs::imread(file, imgcodecs::IMREAD_COLOR).map_err(|source| {
                    FrameReadError::OpenCv {
                        path: file.clone(),
                        source,
                    }
                })?;
                if image.empty() {
                    return Err(FrameReadError::BadImage(file.clone()));
                }
                *frame = image;
                true
            }
        };
        if got {
            self.frames_read += 1;
        }
        Ok(got)
    }

    /// Starts again from the first frame.
    pub fn rewind(&mut self) -> Result<(), FrameReadError> {
        match &mut self.input {
            Input::Video(capture) => {
                capture
                    .set(videoio::CAP_PROP_POS_FRAMES, 0.0)
                    .map_err(|source| FrameReadError::OpenCv {
                        path: self.path.clone(),
                        source,
                    })?;
            }
            Input::Images { next, .. } => *next = 0,
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{CV_8UC3, Scalar};

    #[test]
    fn folder_in_name_order_and_errors() {
        let dir = tempfile::tempdir().expect("tempdir");
        for (name, value) in [("b.png", 20.0), ("a.png", 10.0), ("c.png", 30.0)] {
            let img =
                Mat::new_rows_cols_with_default(8, 8, CV_8UC3, Scalar::all(value)).expect("mat");
            imgcodecs::imwrite_def(dir.path().join(name), &img).expect("write");
        }
        std::fs::write(dir.path().join("notes.txt"), "not an image").expect("write");
        let mut reader = FrameReader::open(dir.path()).expect("open");
        let mut frame = Mat::default();
        let mut seen = Vec::new();
        while reader.read(&mut frame).expect("read") {
            seen.push(*frame.at_2d::<opencv::core::Vec3b>(0, 0).expect("pixel"));
        }
        assert_eq!(
            seen.iter().map(|p| p[0]).collect::<Vec<_>>(),
            vec![10, 20, 30]
        );
        reader.rewind().expect("rewind");
        assert!(reader.read(&mut frame).expect("read again"));

        let empty = tempfile::tempdir().expect("tempdir");
        assert!(matches!(
            FrameReader::open(empty.path()),
            Err(FrameReadError::NoImages(_))
        ));
        assert!(matches!(
            FrameReader::open(Path::new("/no/such/video.mp4")),
            Err(FrameReadError::Missing(_))
        ));
        let junk = dir.path().join("junk.mp4");
        std::fs::write(&junk, "this is not a video").expect("write");
        assert!(FrameReader::open(&junk).is_err());
    }
}
