//! Camera frames in the recording and the live view (`glide-record --frames every:N|all`):
//! each chosen frame JPEG-compressed with the detected marker drawn on it — its outline
//! projected from the hand observation made from that frame, green when trusted, amber when
//! ambiguous, "marker not found" when the detector did not see it — as a
//! `foxglove.CompressedImage` on [`CAMERA_TOPIC`] (`frame_id` "camera", the frame of
//! `/view/tf`).
//!
//! The encoding runs on a [`FrameWorker`] thread on the normal scheduler: the recorder reads
//! the services at a real-time priority and must not spend it compressing images, which would
//! take a core from the camera and the detector. Frames the worker cannot take in time are
//! dropped and counted, never queued without bound.

use std::collections::VecDeque;
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, TrySendError, sync_channel};

use foxglove::messages::{CompressedImage, Timestamp};
use glide_vision::CameraIntrinsics;
use ipc_types::{FrameHeader, HandObservation, PixelFormat};
use opencv::core::{Mat, Point, Scalar, Vector};
use opencv::prelude::*;

/// The images' channel.
pub const CAMERA_TOPIC: &str = "/view/camera";
/// JPEG quality (OpenCV's 0–100): small files, the marker's outline still sharp.
const JPEG_QUALITY: i32 = 80;
/// Frames waiting for their hand observation, at most (the detector's latency is ~1 frame).
const PENDING_FRAMES: usize = 4;

/// Which frames are recorded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameSelection {
    /// None (the services' values are recorded in any case).
    None,
    /// Every n-th camera frame (by its sequence number; 1: all).
    Every(u64),
}

impl std::str::FromStr for FrameSelection {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, String> {
        match text {
            "none" => Ok(FrameSelection::None),
            "all" => Ok(FrameSelection::Every(1)),
            _ => match text.strip_prefix("every:").map(str::parse::<u64>) {
                Some(Ok(n)) if n >= 1 => Ok(FrameSelection::Every(n)),
                _ => Err(format!(
                    "{text:?}: expected none, all or every:N with N a whole number from 1"
                )),
            },
        }
    }
}

impl FrameSelection {
    /// Whether the frame with sequence number `seq` is recorded.
    pub fn takes(self, seq: u64) -> bool {
        matches!(self, FrameSelection::Every(n) if seq.is_multiple_of(n))
    }
}

/// Why a frame could not be encoded.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    /// The header does not describe the pixels.
    #[error("frame {seq}: {why}")]
    Geometry { seq: u64, why: String },
    /// OpenCV failed.
    #[error("frame {seq}: OpenCV: {why}")]
    OpenCv { seq: u64, why: String },
}

/// A frame copied out of shared memory for the worker.
#[derive(Debug, Clone)]
pub struct FrameCopy {
    /// Its header (sequence number, capture and publish times, geometry).
    pub header: FrameHeader,
    /// Its pixels, `header.row_stride_bytes` a row.
    pub pixels: Vec<u8>,
}

/// Draws and compresses frames.
#[derive(Debug, Clone)]
pub struct Annotator {
    /// The camera's intrinsics (to project the marker's corners).
    pub intrinsics: CameraIntrinsics,
    /// The hand marker's side, metres.
    pub marker_side_m: f64,
}

fn cv(seq: u64) -> impl Fn(opencv::Error) -> FrameError {
    move |e| FrameError::OpenCv {
        seq,
        why: e.to_string(),
    }
}

impl Annotator {
    /// The marker's four corners in the image, pixels, from `hand`'s pose (OpenCV's
    /// `projectPoints` with the distortion).
    fn corners_px(&self, hand: &HandObservation, seq: u64) -> Result<Vec<Point>, FrameError> {
        let h = self.marker_side_m / 2.0;
        let object: Vector<opencv::core::Point3d> = [(-h, h), (h, h), (h, -h), (-h, -h)]
            .iter()
            .map(|&(x, y)| opencv::core::Point3d::new(x, y, 0.0))
            .collect();
        let rvec = Mat::from_slice(&hand.marker_rotation_cam)
            .map_err(cv(seq))?
            .try_clone()
            .map_err(cv(seq))?;
        let tvec = Mat::from_slice(&hand.marker_in_cam_m)
            .map_err(cv(seq))?
            .try_clone()
            .map_err(cv(seq))?;
        let k = self.intrinsics.camera_matrix();
        let camera =
            Mat::from_slice_2d(&[[k[0], k[1], k[2]], [k[3], k[4], k[5]], [k[6], k[7], k[8]]])
                .map_err(cv(seq))?;
        let distortion = if self.intrinsics.distortion.is_empty() {
            Mat::from_slice(&[0.0f64; 5])
        } else {
            Mat::from_slice(&self.intrinsics.distortion)
        }
        .map_err(cv(seq))?
        .try_clone()
        .map_err(cv(seq))?;
        let mut image: Vector<opencv::core::Point2d> = Vector::new();
        opencv::calib3d::project_points_def(
            &object,
            &rvec,
            &tvec,
            &camera,
            &distortion,
            &mut image,
        )
        .map_err(cv(seq))?;
        Ok(image
            .iter()
            .filter(|p| p.x.is_finite() && p.y.is_finite() && p.x.abs() < 1e5 && p.y.abs() < 1e5)
            .map(|p| Point::new(p.x.round() as i32, p.y.round() as i32))
            .collect())
    }

    /// `frame` as a JPEG with `hand` (the observation made from it, if any) drawn on it.
    pub fn encode(
        &self,
        frame: &FrameCopy,
        hand: Option<&HandObservation>,
    ) -> Result<CompressedImage, FrameError> {
        let head = &frame.header;
        let seq = head.stamp.seq;
        let format =
            PixelFormat::from_u32(head.pixel_format).ok_or_else(|| FrameError::Geometry {
                seq,
                why: format!("pixel format {}", head.pixel_format),
            })?;
        let view = glide_vision::mats::view(
            &frame.pixels,
            head.width_px,
            head.height_px,
            format,
            head.row_stride_bytes as usize,
        )
        .map_err(|e| FrameError::Geometry {
            seq,
            why: e.to_string(),
        })?;
        let mut image = Mat::default();
        match format {
            PixelFormat::Gray8 => {
                opencv::imgproc::cvt_color_def(&view, &mut image, opencv::imgproc::COLOR_GRAY2BGR)
                    .map_err(cv(seq))?
            }
            PixelFormat::Bgr8 => view.copy_to(&mut image).map_err(cv(seq))?,
        }
        let (text, colour) = match hand {
            Some(h) if h.visible == 1 => {
                let colour = if h.ambiguous == 1 || h.orientation_jump == 1 {
                    Scalar::new(0.0, 170.0, 255.0, 0.0)
                } else {
                    Scalar::new(0.0, 220.0, 0.0, 0.0)
                };
                let corners: Vector<Vector<Point>> =
                    Vector::from_iter([Vector::from_iter(self.corners_px(h, seq)?)]);
                opencv::imgproc::polylines(
                    &mut image,
                    &corners,
                    true,
                    colour,
                    2,
                    opencv::imgproc::LINE_AA,
                    0,
                )
                .map_err(cv(seq))?;
                (
                    format!(
                        "frame {seq}: marker {} at {:.2} m, {:.2} px",
                        h.marker_id,
                        nalgebra::Vector3::from(h.marker_in_cam_m).norm(),
                        h.reprojection_error_px
                    ),
                    colour,
                )
            }
            Some(_) => (
                format!("frame {seq}: marker not found"),
                Scalar::new(0.0, 0.0, 255.0, 0.0),
            ),
            None => (
                format!("frame {seq}: no observation"),
                Scalar::new(200.0, 200.0, 200.0, 0.0),
            ),
        };
        opencv::imgproc::put_text(
            &mut image,
            &text,
            Point::new(10, 28),
            opencv::imgproc::FONT_HERSHEY_SIMPLEX,
            0.7,
            colour,
            2,
            opencv::imgproc::LINE_AA,
            false,
        )
        .map_err(cv(seq))?;
        let mut jpeg: Vector<u8> = Vector::new();
        let params: Vector<i32> =
            Vector::from_iter([opencv::imgcodecs::IMWRITE_JPEG_QUALITY, JPEG_QUALITY]);
        opencv::imgcodecs::imencode(".jpg", &image, &mut jpeg, &params).map_err(cv(seq))?;
        let t = head.stamp.origin_capture_ns;
        Ok(CompressedImage {
            timestamp: Some(Timestamp::new(
                (t / 1_000_000_000) as u32,
                (t % 1_000_000_000) as u32,
            )),
            frame_id: "camera".into(),
            data: jpeg.to_vec().into(),
            format: "jpeg".into(),
        })
    }
}

enum Input {
    Frame(FrameCopy),
    Hand(HandObservation),
}

/// An encoded frame: its publish time (the log time) and the image.
pub type Encoded = (u64, CompressedImage);

/// The thread that pairs frames with their hand observations and encodes them.
pub struct FrameWorker {
    input: SyncSender<Input>,
    output: Receiver<Result<Encoded, FrameError>>,
    /// Frames dropped because the worker was behind.
    pub dropped: u64,
}

/// Pairs frames with observations: a frame waits for the observation made from it (same
/// sequence number), for at most [`PENDING_FRAMES`] newer frames.
#[derive(Default)]
struct Pairing {
    pending: VecDeque<FrameCopy>,
}

impl Pairing {
    /// What is ready to encode after `input`: frames with their observation (or none, when
    /// it never came in time).
    fn take(&mut self, input: Input) -> Vec<(FrameCopy, Option<HandObservation>)> {
        let mut ready = Vec::new();
        match input {
            Input::Frame(frame) => {
                self.pending.push_back(frame);
                while self.pending.len() > PENDING_FRAMES {
                    if let Some(old) = self.pending.pop_front() {
                        ready.push((old, None));
                    }
                }
            }
            Input::Hand(hand) => {
                // Frames older than the one this hand is from will not get theirs any more.
                while self
                    .pending
                    .front()
                    .is_some_and(|f| f.header.stamp.seq < hand.stamp.origin_seq)
                {
                    if let Some(old) = self.pending.pop_front() {
                        ready.push((old, None));
                    }
                }
                if self
                    .pending
                    .front()
                    .is_some_and(|f| f.header.stamp.seq == hand.stamp.origin_seq)
                    && let Some(frame) = self.pending.pop_front()
                {
                    ready.push((frame, Some(hand)));
                }
            }
        }
        ready
    }
}

impl FrameWorker {
    /// Starts the worker thread on the normal scheduler.
    pub fn start(annotator: Annotator) -> std::io::Result<Self> {
        let (input, worker_input) = sync_channel::<Input>(2 * PENDING_FRAMES);
        let (worker_output, output) = sync_channel(2 * PENDING_FRAMES);
        std::thread::Builder::new()
            .name("frames".into())
            .spawn(move || {
                glide_runtime::stage::this_thread_on_normal_scheduler();
                let mut pairing = Pairing::default();
                while let Ok(input) = worker_input.recv() {
                    for (frame, hand) in pairing.take(input) {
                        let encoded = annotator
                            .encode(&frame, hand.as_ref())
                            .map(|image| (frame.header.stamp.publish_ns, image));
                        if worker_output.send(encoded).is_err() {
                            return;
                        }
                    }
                }
            })?;
        Ok(Self {
            input,
            output,
            dropped: 0,
        })
    }

    /// Hands a frame to the worker; dropped (and counted) when it is behind.
    pub fn frame(&mut self, frame: FrameCopy) {
        if let Err(TrySendError::Full(_)) = self.input.try_send(Input::Frame(frame)) {
            self.dropped += 1;
        }
    }

    /// Hands the worker a hand observation, to draw on its frame.
    pub fn hand(&mut self, hand: &HandObservation) {
        // A hand that does not fit now loses only its drawing: its frame goes out plain.
        let _ = self.input.try_send(Input::Hand(*hand));
    }

    /// The frames encoded since the last call.
    pub fn encoded(&self) -> Vec<Result<Encoded, FrameError>> {
        let mut out = Vec::new();
        loop {
            match self.output.try_recv() {
                Ok(e) => out.push(e),
                Err(TryRecvError::Empty | TryRecvError::Disconnected) => return out,
            }
        }
    }

    /// Stops taking frames and returns the ones still being encoded.
    pub fn finish(self) -> Vec<Result<Encoded, FrameError>> {
        let Self { input, output, .. } = self;
        drop(input);
        output.iter().collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::Stamp;

    fn frame(seq: u64) -> FrameCopy {
        let (w, h) = (320u32, 240u32);
        let header = FrameHeader {
            stamp: Stamp {
                seq,
                origin_seq: seq,
                origin_capture_ns: seq * 33_000_000,
                publish_ns: seq * 33_000_000 + 1,
                ..Stamp::default()
            },
            width_px: w,
            height_px: h,
            row_stride_bytes: w,
            pixel_format: PixelFormat::Gray8 as u32,
            payload_len_bytes: (w * h) as u64,
        };
        FrameCopy {
            header,
            pixels: vec![128; (w * h) as usize],
        }
    }

    fn hand(origin_seq: u64, visible: u8) -> HandObservation {
        HandObservation {
            stamp: Stamp {
                origin_seq,
                ..Stamp::default()
            },
            visible,
            marker_id: 7,
            marker_in_cam_m: [0.0, 0.0, 0.5],
            marker_rotation_cam: [std::f64::consts::PI, 0.0, 0.0],
            ..HandObservation::default()
        }
    }

    #[test]
    fn selections_parse_and_pick_frames() {
        assert_eq!("none".parse::<FrameSelection>(), Ok(FrameSelection::None));
        assert_eq!(
            "all".parse::<FrameSelection>(),
            Ok(FrameSelection::Every(1))
        );
        assert_eq!(
            "every:5".parse::<FrameSelection>(),
            Ok(FrameSelection::Every(5))
        );
        for bad in ["every:0", "every:", "some", "every:x"] {
            assert!(
                bad.parse::<FrameSelection>()
                    .is_err_and(|e| e.contains("every:N")),
                "{bad}"
            );
        }
        assert!(
            FrameSelection::Every(5).takes(10)
                && !FrameSelection::Every(5).takes(11)
                && !FrameSelection::None.takes(10)
        );
    }

    #[test]
    fn a_frame_waits_for_its_observation_but_not_for_ever() {
        let mut p = Pairing::default();
        assert!(p.take(Input::Frame(frame(1))).is_empty());
        assert!(p.take(Input::Frame(frame(2))).is_empty());
        let ready = p.take(Input::Hand(hand(2, 1)));
        assert_eq!(
            ready
                .iter()
                .map(|(f, h)| (f.header.stamp.seq, h.is_some()))
                .collect::<Vec<_>>(),
            vec![(1, false), (2, true)]
        );
        for seq in 3..=7 {
            let ready = p.take(Input::Frame(frame(seq)));
            assert_eq!(ready.len(), usize::from(seq == 7), "frame {seq}");
        }
    }

    #[test]
    fn the_marker_is_drawn_where_it_projects() {
        let annotator = Annotator {
            intrinsics: CameraIntrinsics::pinhole(320, 240, 400.0),
            marker_side_m: 0.1,
        };
        let image = annotator
            .encode(&frame(3), Some(&hand(3, 1)))
            .expect("encode");
        assert_eq!(image.format, "jpeg");
        let jpeg = Vector::<u8>::from_slice(&image.data);
        let decoded =
            opencv::imgcodecs::imdecode(&jpeg, opencv::imgcodecs::IMREAD_COLOR).expect("decode");
        assert_eq!((decoded.cols(), decoded.rows()), (320, 240));
        // The marker 0.1 m wide at 0.5 m, f = 400 px: its corners at the centre ± 40 px.
        let green = |x: i32, y: i32| {
            let p = decoded.at_2d::<opencv::core::Vec3b>(y, x).expect("pixel");
            p[1] > 150 && p[0] < 100 && p[2] < 100
        };
        assert!(
            green(200, 160) || green(199, 159) || green(201, 161),
            "the outline's corner"
        );
        assert!(
            !green(160, 120),
            "inside the outline the frame is untouched"
        );
        let plain = annotator
            .encode(&frame(4), Some(&hand(4, 0)))
            .expect("encode");
        assert!(!plain.data.is_empty());
    }
}
