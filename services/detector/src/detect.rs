//! ArUco detection and IPPE pose estimation on one grey image: OpenCV finds the markers, the
//! corners are refined (edge lines by default), and `solvePnPGeneric` with `IPPE_SQUARE`
//! returns both pose solutions with their reprojection errors, and each one's position
//! uncertainty. The search can be limited to a region of the frame (`search`).

use nalgebra::{UnitQuaternion, Vector3};
use opencv::core::{self, Mat, Point2d, Point2f, Point3d, Ptr, Rect, Size, TermCriteria, Vector};
use opencv::prelude::*;
use opencv::{aruco, calib3d, imgproc};

use glide_vision::markers::ArucoDictionary;

use crate::params::CornerRefinement;
use glide_vision::{CameraIntrinsics, mats};

use crate::ambiguity::PoseCandidate;
use crate::deblur;
use crate::refine::{self, EdgePoints, EdgeRefineParams, GrayImage};
use crate::search::{Half, Region};

/// Where in the frame OpenCV looks for markers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Area {
    /// The whole frame at full resolution.
    Whole,
    /// A region at full resolution.
    Region(Region),
    /// A half of the frame (see [`Half::columns`]) at half resolution (a quarter of its
    /// pixels; markers under about 20 px a side are missed); corners are refined on the
    /// full-resolution frame all the same.
    HalfResolution(Half),
    /// A region restored from a motion blur along `smear_px` (the image displacement over the
    /// exposure, pixels; see [`crate::deblur`]) with noise-to-signal ratio `nsr`; corners are
    /// found and refined on the restored region, and their noise is taken as at least
    /// [`RESTORED_SIGMA_PER_SMEAR`] of the smear.
    Restored {
        /// The region.
        region: Region,
        /// The smear, pixels.
        smear_px: (f64, f64),
        /// Wiener's noise-to-signal ratio.
        nsr: f64,
    },
}

/// The corner noise assumed at least, pixels: a residual of four corners can be far below the
/// corners' real scatter (two degrees of freedom), so the covariance never assumes better.
const MIN_CORNER_SIGMA_PX: f64 = 0.1;

/// On a region restored from motion blur, the corners' noise assumed at least, as a share of
/// the smear's length: the smear is predicted from the track, and a smear 10 % off leaves
/// (and a restoration rings with) a residual blur of that share of it; half of that is taken
/// as the corners' spread, so a pose from a 20 px smear is trusted to 1 px a corner, ten times
/// less than a sharp one.
pub const RESTORED_SIGMA_PER_SMEAR: f64 = 0.05;

/// In a region search, the marker's smallest cell (pixels) from which OpenCV's smallest
/// thresholding window is left out.
pub const MIN_CELL_FOR_WIDE_WINDOWS_PX: f64 = 3.0;

/// Most markers handled in one frame (the rest are ignored).
pub const MAX_MARKERS: usize = 16;

/// One marker found in a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerDetection {
    /// Its id.
    pub id: u32,
    /// Refined corners in OpenCV's order (top-left, top-right, bottom-right, bottom-left of
    /// the marker), image pixels (undistorted ones when edge lines refined them on a camera
    /// with lens distortion).
    pub corners_px: [(f64, f64); 4],
    /// Mean side length, pixels.
    pub size_px: f64,
    /// The corners were refined by the configured method (false: it failed, contour corners
    /// used).
    pub refined: bool,
    /// The pose solutions (one or two are valid, see `candidate_count`).
    pub candidates: [PoseCandidate; 2],
    /// How many of `candidates` are valid (0 when no pose could be computed).
    pub candidate_count: usize,
}

impl MarkerDetection {
    /// The valid pose candidates.
    pub fn candidates(&self) -> &[PoseCandidate] {
        &self.candidates[..self.candidate_count]
    }
}

/// Detects markers of one dictionary with one camera.
pub struct MarkerDetector {
    dictionary: Ptr<aruco::Dictionary>,
    parameters: Ptr<aruco::DetectorParameters>,
    /// The same, for a region search (see `region_parameters`).
    region_search: Ptr<aruco::DetectorParameters>,
    refinement: CornerRefinement,
    edge_params: EdgeRefineParams,
    intrinsics: CameraIntrinsics,
    camera_matrix: Mat,
    distortion: Mat,
    no_distortion: Mat,
    corners: Vector<Vector<Point2f>>,
    ids: Vector<i32>,
    rejected: Vector<Vector<Point2f>>,
    edges: EdgePoints,
    object_points: Vector<Point3d>,
    image_points: Vector<Point2d>,
    rvecs: Vector<Mat>,
    tvecs: Vector<Mat>,
    errors: Mat,
    subpix: Vector<Point2f>,
    projected: Vector<Point2d>,
    jacobian: Mat,
    half: Mat,
    /// The corners' noise assumed at least this frame, pixels (see
    /// [`MarkerDetector::assume_smear`]).
    corner_sigma_floor_px: f64,
    /// The restored region and the restoration's scratch (see `Area::Restored`).
    restored: Mat,
    restore_scratch: deblur::DeblurScratch,
}

/// OpenCV failed.
#[derive(Debug, thiserror::Error)]
#[error("OpenCV: {0}")]
pub struct DetectError(#[from] pub opencv::Error);

/// Edge-line refinement's result: the corners, whether the refinement worked, and whether
/// the corners are in undistorted pixel coordinates.
type RefinedCorners = ([(f64, f64); 4], bool, bool);

impl MarkerDetector {
    /// A detector for `dictionary` seen through `intrinsics`.
    pub fn new(
        dictionary: ArucoDictionary,
        refinement: CornerRefinement,
        intrinsics: &CameraIntrinsics,
    ) -> Result<Self, DetectError> {
        let mut parameters = aruco::DetectorParameters::create()?;
        // Our refinement (or cornerSubPix below) runs on the marker region only; OpenCV's
        // built-in refinement would run first for nothing.
        parameters
            .set_corner_refinement_method(aruco::CornerRefineMethod::CORNER_REFINE_NONE as i32);
        let k = intrinsics.camera_matrix();
        let camera_matrix =
            Mat::from_slice_2d(&[[k[0], k[1], k[2]], [k[3], k[4], k[5]], [k[6], k[7], k[8]]])?;
        let distortion = if intrinsics.distortion.is_empty() {
            Mat::from_slice(&[0.0f64; 5])?.try_clone()?
        } else {
            Mat::from_slice(&intrinsics.distortion)?.try_clone()?
        };
        let mut region_search = aruco::DetectorParameters::create()?;
        region_search
            .set_corner_refinement_method(aruco::CornerRefineMethod::CORNER_REFINE_NONE as i32);
        Ok(Self {
            dictionary: mats::dictionary(dictionary)?,
            parameters,
            region_search,
            refinement,
            edge_params: EdgeRefineParams::new(dictionary.bits()),
            intrinsics: intrinsics.clone(),
            camera_matrix,
            distortion,
            no_distortion: Mat::from_slice(&[0.0f64; 5])?.try_clone()?,
            corners: Vector::new(),
            ids: Vector::new(),
            rejected: Vector::new(),
            edges: EdgePoints::default(),
            object_points: Vector::with_capacity(4),
            image_points: Vector::with_capacity(4),
            rvecs: Vector::new(),
            tvecs: Vector::new(),
            errors: Mat::default(),
            subpix: Vector::with_capacity(4),
            projected: Vector::with_capacity(4),
            jacobian: Mat::default(),
            half: Mat::default(),
            corner_sigma_floor_px: MIN_CORNER_SIGMA_PX,
            restored: Mat::default(),
            restore_scratch: deblur::DeblurScratch::default(),
        })
    }

    /// OpenCV's parameters for a region search, where the marker's size is known: shapes whose
    /// perimeter is under four times the smallest side the tracked marker can have there
    /// (`Region::min_side_px`) are not candidates, and when that side gives cells of at least
    /// [`MIN_CELL_FOR_WIDE_WINDOWS_PX`] the 3-px thresholding window (which only suits cells of
    /// a few pixels and turns noise and clutter into contours) is skipped.
    fn region_parameters(&mut self, r: Region) {
        let longest = f64::from(r.width.max(r.height).max(1));
        let min_perimeter_px = 4.0 * f64::from(r.min_side_px);
        let defaults = &self.parameters;
        let rate = (min_perimeter_px / longest).clamp(
            defaults.min_marker_perimeter_rate(),
            defaults.max_marker_perimeter_rate(),
        );
        self.region_search.set_min_marker_perimeter_rate(rate);
        let cell_px = f64::from(r.min_side_px) / (self.edge_params.bits as f64 + 2.0);
        let window_min = defaults.adaptive_thresh_win_size_min();
        let step = defaults.adaptive_thresh_win_size_step();
        let wide_only = cell_px >= MIN_CELL_FOR_WIDE_WINDOWS_PX
            && window_min + step <= defaults.adaptive_thresh_win_size_max();
        self.region_search
            .set_adaptive_thresh_win_size_min(if wide_only {
                window_min + step
            } else {
                window_min
            });
    }

    /// The marker is expected to be smeared over `length_px` pixels in the frames detected from
    /// now on (0: sharp): corners found on the frame as it is can then lie anywhere along the
    /// smear, so their noise is taken as at least that of a uniform spread over it,
    /// `length / √12`. Not finite or negative: sharp.
    pub fn assume_smear(&mut self, length_px: f64) {
        let spread = if length_px.is_finite() && length_px > 0.0 {
            length_px / 12f64.sqrt()
        } else {
            0.0
        };
        self.corner_sigma_floor_px = spread.max(MIN_CORNER_SIGMA_PX);
    }

    /// The camera this detector assumes.
    pub fn intrinsics(&self) -> &CameraIntrinsics {
        &self.intrinsics
    }

    /// Finds markers in `area` of the grey image `gray` (corners in the whole image's pixels
    /// whatever the area) and estimates the pose of each whose side `side_of(id)` knows
    /// (metres); others are skipped. Detections go into `out` (cleared first; at most
    /// [`MAX_MARKERS`]). A region OpenCV refuses is an error; the caller then searches the
    /// whole frame.
    pub fn detect(
        &mut self,
        gray: &(impl MatTraitConst + core::ToInputArray),
        area: Area,
        side_of: impl Fn(u32) -> Option<f64>,
        out: &mut Vec<MarkerDetection>,
    ) -> Result<(), DetectError> {
        out.clear();
        // Each area's pixels to the whole image's: x_whole = scale * x + offset.
        let (scale, offset) = match area {
            Area::Whole => {
                aruco::detect_markers(
                    gray,
                    &self.dictionary,
                    &mut self.corners,
                    &mut self.ids,
                    &self.parameters,
                    &mut self.rejected,
                )?;
                (1.0, (0.0, 0.0))
            }
            Area::Region(r) => {
                let sub = Mat::roi(gray, Rect::new(r.x, r.y, r.width, r.height))?;
                self.region_parameters(r);
                aruco::detect_markers(
                    &sub,
                    &self.dictionary,
                    &mut self.corners,
                    &mut self.ids,
                    &self.region_search,
                    &mut self.rejected,
                )?;
                (1.0, (r.x as f32, r.y as f32))
            }
            Area::HalfResolution(half) => {
                let (x0, x1) = half.columns(gray.cols().max(0) as u32, gray.rows().max(0) as u32);
                let (x0, width) = (x0 as i32, (x1 - x0) as i32);
                let part = Mat::roi(gray, Rect::new(x0, 0, width, gray.rows()))?;
                imgproc::resize(
                    &part,
                    &mut self.half,
                    Size::new(width / 2, gray.rows() / 2),
                    0.0,
                    0.0,
                    imgproc::INTER_AREA,
                )?;
                aruco::detect_markers(
                    &self.half,
                    &self.dictionary,
                    &mut self.corners,
                    &mut self.ids,
                    &self.parameters,
                    &mut self.rejected,
                )?;
                // Half-resolution pixel i averages whole pixels 2i and 2i + 1: its centre is 2i + 0.5.
                (2.0, (x0 as f32 + 0.5, 0.5))
            }
            Area::Restored {
                region: r,
                smear_px,
                nsr,
            } => {
                let sub = Mat::roi(gray, Rect::new(r.x, r.y, r.width, r.height))?;
                deblur::wiener_deblur(
                    &sub,
                    smear_px,
                    nsr,
                    &mut self.restore_scratch,
                    &mut self.restored,
                )?;
                self.region_parameters(r);
                aruco::detect_markers(
                    &self.restored,
                    &self.dictionary,
                    &mut self.corners,
                    &mut self.ids,
                    &self.region_search,
                    &mut self.rejected,
                )?;
                // Corners stay in the region's pixels until refined on the restored region.
                (1.0, (0.0, 0.0))
            }
        };
        let (offset_px, min_sigma_px) = match area {
            Area::Restored {
                region, smear_px, ..
            } => (
                (f64::from(region.x), f64::from(region.y)),
                (RESTORED_SIGMA_PER_SMEAR * smear_px.0.hypot(smear_px.1)).max(MIN_CORNER_SIGMA_PX),
            ),
            _ => ((0.0, 0.0), self.corner_sigma_floor_px),
        };
        if !matches!(area, Area::Whole | Area::Restored { .. }) {
            let moved: Vector<Vector<Point2f>> = self
                .corners
                .iter()
                .map(|c| {
                    c.iter()
                        .map(|p| Point2f::new(scale * p.x + offset.0, scale * p.y + offset.1))
                        .collect()
                })
                .collect();
            self.corners = moved;
        }
        // Corners are refined on the image they were found in: the restored region (then moved
        // to the frame's pixels), or the frame.
        if matches!(area, Area::Restored { .. }) {
            let restored = std::mem::take(&mut self.restored);
            let posed = self.pose_found(&restored, offset_px, min_sigma_px, &side_of, out);
            self.restored = restored;
            posed
        } else {
            self.pose_found(gray, offset_px, min_sigma_px, &side_of, out)
        }
    }

    /// Refines the corners OpenCV found in `image` (whose pixel (0, 0) is the frame's
    /// `offset_px`) and poses each marker `side_of` knows, corners noisy by at least
    /// `min_sigma_px`, into `out`.
    fn pose_found(
        &mut self,
        image: &(impl MatTraitConst + core::ToInputArray),
        offset_px: (f64, f64),
        min_sigma_px: f64,
        side_of: &impl Fn(u32) -> Option<f64>,
        out: &mut Vec<MarkerDetection>,
    ) -> Result<(), DetectError> {
        let gray = gray_image(image);
        let moved = |c: [(f64, f64); 4]| c.map(|(x, y)| (x + offset_px.0, y + offset_px.1));
        for i in 0..self.ids.len().min(MAX_MARKERS) {
            let id = self.ids.get(i)?;
            let Ok(id) = u32::try_from(id) else { continue };
            let Some(side_m) = side_of(id) else { continue };
            let raw = self.corners.get(i)?;
            if raw.len() != 4 {
                continue;
            }
            let mut corners = [(0.0, 0.0); 4];
            for (k, c) in corners.iter_mut().enumerate() {
                let p = raw.get(k)?;
                *c = (p.x as f64, p.y as f64);
            }
            let (refined_corners, refined, undistorted) = match (self.refinement, gray) {
                (CornerRefinement::EdgeLines, Some(img)) => {
                    self.refine_edges(&img, &corners, offset_px)?
                }
                (CornerRefinement::Subpix, _) => {
                    (moved(self.refine_subpix(image, &raw)?), true, false)
                }
                _ => (moved(corners), false, false),
            };
            let corners = moved(corners);
            let final_corners = if refined { refined_corners } else { corners };
            let size_px = (0..4)
                .map(|k| {
                    let (a, b) = (final_corners[k], final_corners[(k + 1) % 4]);
                    (a.0 - b.0).hypot(a.1 - b.1)
                })
                .sum::<f64>()
                / 4.0;
            let mut detection = MarkerDetection {
                id,
                corners_px: final_corners,
                size_px,
                refined,
                candidates: [PoseCandidate {
                    rotation: UnitQuaternion::identity(),
                    translation: Vector3::zeros(),
                    error_px: f64::INFINITY,
                    position_std_m: [f64::INFINITY; 3],
                }; 2],
                candidate_count: 0,
            };
            self.solve(
                &final_corners,
                side_m,
                refined && undistorted,
                min_sigma_px,
                &mut detection,
            )?;
            out.push(detection);
        }
        Ok(())
    }

    /// Edge-line refinement. Returns the corners, whether it worked, and whether they are in
    /// undistorted pixel coordinates (when the camera has distortion, the edge points are
    /// undistorted before the lines are fitted, since edges are straight only there).
    /// `corners` and the edge points are in `image`'s pixels, whose (0, 0) is the frame's
    /// `offset_px`; the corners returned are the frame's.
    fn refine_edges(
        &mut self,
        image: &GrayImage<'_>,
        corners_in_image: &[(f64, f64); 4],
        offset_px: (f64, f64),
    ) -> Result<RefinedCorners, DetectError> {
        let corners = &corners_in_image.map(|(x, y)| (x + offset_px.0, y + offset_px.1));
        if !refine::find_edge_points(image, corners_in_image, &self.edge_params, &mut self.edges) {
            return Ok((*corners, false, false));
        }
        if offset_px != (0.0, 0.0) {
            for k in 0..4 {
                for p in self.edges.side_mut(k) {
                    *p = (p.0 + offset_px.0, p.1 + offset_px.1);
                }
            }
        }
        let distorted = self.intrinsics.distortion.iter().any(|d| *d != 0.0);
        if distorted {
            for k in 0..4 {
                let side = self.edges.side_mut(k);
                if side.is_empty() {
                    continue;
                }
                let src: Vector<Point2d> = side.iter().map(|(x, y)| Point2d::new(*x, *y)).collect();
                let mut dst: Vector<Point2d> = Vector::new();
                calib3d::undistort_points(
                    &src,
                    &mut dst,
                    &self.camera_matrix,
                    &self.distortion,
                    &core::no_array(),
                    &self.camera_matrix,
                )?;
                for (p, q) in side.iter_mut().zip(dst.iter()) {
                    *p = (q.x, q.y);
                }
            }
        }
        match refine::corners_from_edges(&self.edges, self.edge_params.min_points) {
            Some(refined) => {
                // Distorted coordinates can move further; otherwise a refined corner must stay
                // near the contour corner, or the fit latched onto something else.
                let cell = corners_side(corners) / (self.edge_params.bits as f64 + 2.0);
                let limit = (0.5 * cell).max(2.0);
                let sane = distorted
                    || (0..4).all(|k| {
                        (refined[k].0 - corners[k].0).hypot(refined[k].1 - corners[k].1) <= limit
                    });
                Ok(if sane {
                    (refined, true, distorted)
                } else {
                    (*corners, false, false)
                })
            }
            None => Ok((*corners, false, false)),
        }
    }

    fn refine_subpix(
        &mut self,
        gray: &(impl MatTraitConst + core::ToInputArray),
        raw: &Vector<Point2f>,
    ) -> Result<[(f64, f64); 4], DetectError> {
        self.subpix.clear();
        for p in raw.iter() {
            self.subpix.push(p);
        }
        let criteria =
            TermCriteria::new(core::TermCriteria_COUNT + core::TermCriteria_EPS, 30, 0.01)?;
        imgproc::corner_sub_pix(
            gray,
            &mut self.subpix,
            Size::new(5, 5),
            Size::new(-1, -1),
            criteria,
        )?;
        let mut out = [(0.0, 0.0); 4];
        for (k, c) in out.iter_mut().enumerate() {
            let p = self.subpix.get(k)?;
            *c = (p.x as f64, p.y as f64);
        }
        Ok(out)
    }

    /// Both IPPE solutions with their RMS reprojection errors.
    fn solve(
        &mut self,
        corners: &[(f64, f64); 4],
        side_m: f64,
        undistorted: bool,
        min_sigma_px: f64,
        detection: &mut MarkerDetection,
    ) -> Result<(), DetectError> {
        let h = side_m / 2.0;
        self.object_points.clear();
        for (x, y) in [(-h, h), (h, h), (h, -h), (-h, -h)] {
            self.object_points.push(Point3d::new(x, y, 0.0));
        }
        self.image_points.clear();
        for (x, y) in corners {
            self.image_points.push(Point2d::new(*x, *y));
        }
        let distortion = if undistorted {
            &self.no_distortion
        } else {
            &self.distortion
        };
        let solutions = calib3d::solve_pnp_generic(
            &self.object_points,
            &self.image_points,
            &self.camera_matrix,
            distortion,
            &mut self.rvecs,
            &mut self.tvecs,
            false,
            calib3d::SolvePnPMethod::SOLVEPNP_IPPE_SQUARE,
            &Mat::default(),
            &Mat::default(),
            &mut self.errors,
        )?;
        let n = (solutions.max(0) as usize)
            .min(2)
            .min(self.rvecs.len())
            .min(self.tvecs.len());
        let mut count = 0;
        for s in 0..n {
            let (rvec, tvec) = (self.rvecs.get(s)?, self.tvecs.get(s)?);
            let r = vec3(&rvec)?;
            let t = vec3(&tvec)?;
            let error_px = if self.errors.total() > s {
                *self.errors.at::<f64>(s as i32)?
            } else {
                f64::INFINITY
            };
            if r.iter().chain(t.iter()).any(|v| !v.is_finite())
                || !error_px.is_finite()
                || t[2] <= 0.0
            {
                continue;
            }
            let Some(position_std_m) =
                self.position_std(&rvec, &tvec, error_px, undistorted, min_sigma_px)?
            else {
                continue;
            };
            detection.candidates[count] = PoseCandidate {
                rotation: UnitQuaternion::from_scaled_axis(Vector3::from(r)),
                translation: Vector3::from(t),
                error_px,
                position_std_m,
            };
            count += 1;
        }
        detection.candidate_count = count;
        Ok(())
    }
}

impl MarkerDetector {
    /// The position's standard deviation along the camera axes for the pose (`rvec`, `tvec`)
    /// of the current object points: `σ² (JᵀJ)⁻¹` with `J` the corners' projection Jacobian
    /// with respect to rotation and translation, and `σ` the corners' noise estimated from the
    /// residual (`error_px`, RMS over 8 coordinates with 6 parameters fitted), at least
    /// `min_sigma_px` ([`MIN_CORNER_SIGMA_PX`], or more on a restored region). `None` when the Jacobian is degenerate.
    fn position_std(
        &mut self,
        rvec: &Mat,
        tvec: &Mat,
        error_px: f64,
        undistorted: bool,
        min_sigma_px: f64,
    ) -> Result<Option<[f64; 3]>, DetectError> {
        let distortion = if undistorted {
            &self.no_distortion
        } else {
            &self.distortion
        };
        calib3d::project_points(
            &self.object_points,
            rvec,
            tvec,
            &self.camera_matrix,
            distortion,
            &mut self.projected,
            &mut self.jacobian,
            0.0,
        )?;
        let rows = self.jacobian.rows();
        if rows != 8 || self.jacobian.cols() < 6 {
            return Ok(None);
        }
        let mut j = nalgebra::SMatrix::<f64, 8, 6>::zeros();
        for row in 0..8 {
            for col in 0..6 {
                j[(row as usize, col as usize)] = *self.jacobian.at_2d::<f64>(row, col)?;
            }
        }
        let sigma = (error_px * (8.0f64 / 2.0).sqrt()).max(min_sigma_px);
        let Some(information_inverse) = (j.transpose() * j).try_inverse() else {
            return Ok(None);
        };
        let covariance = information_inverse * (sigma * sigma);
        let std = [
            covariance[(3, 3)].sqrt(),
            covariance[(4, 4)].sqrt(),
            covariance[(5, 5)].sqrt(),
        ];
        Ok(std.iter().all(|v| v.is_finite()).then_some(std))
    }
}

/// An 8-bit one-channel image's pixels for the edge refinement (`None` for another type).
fn gray_image(image: &impl MatTraitConst) -> Option<GrayImage<'_>> {
    let stride = image.mat_step().first().copied().unwrap_or(0);
    match image.data_bytes() {
        Ok(data) if image.typ() == core::CV_8UC1 => Some(GrayImage {
            data,
            width: image.cols() as usize,
            height: image.rows() as usize,
            stride,
        }),
        _ => None,
    }
}

fn corners_side(c: &[(f64, f64); 4]) -> f64 {
    (0..4)
        .map(|k| (c[k].0 - c[(k + 1) % 4].0).hypot(c[k].1 - c[(k + 1) % 4].1))
        .sum::<f64>()
        / 4.0
}

fn vec3(m: &Mat) -> opencv::Result<[f64; 3]> {
    Ok([*m.at::<f64>(0)?, *m.at::<f64>(1)?, *m.at::<f64>(2)?])
}
