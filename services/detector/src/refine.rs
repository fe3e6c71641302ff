//! Edge-line corner refinement.
//!
//! OpenCV's `cornerSubPix` looks for the saddle of the image gradient at each corner; on a
//! blurred marker the corners are rounded and it converges inwards, so the marker looks smaller
//! and the pose lands 1–2 cm too far at 1.5 m. A straight edge, however, stays where it is
//! under a symmetric blur: the intensity halfway between the black border and the white quiet
//! zone still lies exactly on it. So each side of the black square is located at many points
//! along its middle part (away from the rounded corners) by the sub-pixel position of that
//! half-way crossing on a profile across the edge, a line is fitted through them (total least
//! squares, one round of outlier rejection), and the corners are the intersections of adjacent
//! lines. It touches only a few hundred pixels around the marker.
//!
//! The profile stays within one cell of the edge on either side: inside, the border is one
//! cell wide before the data bits begin; outside, markers are printed with a white margin.

/// An 8-bit grey image borrowed from elsewhere (a shared-memory frame, an OpenCV Mat).
#[derive(Debug, Clone, Copy)]
pub struct GrayImage<'a> {
    /// Pixels, row after row.
    pub data: &'a [u8],
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Bytes from one row to the next.
    pub stride: usize,
}

impl GrayImage<'_> {
    /// Bilinear intensity at (x, y) (pixel centres at integer coordinates), or `None` outside.
    pub fn sample(&self, x: f64, y: f64) -> Option<f64> {
        if !(x >= 0.0 && y >= 0.0) {
            return None;
        }
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        if x0 + 1 >= self.width || y0 + 1 >= self.height {
            return None;
        }
        let (fx, fy) = (x - x0 as f64, y - y0 as f64);
        let at = |xx: usize, yy: usize| self.data.get(yy * self.stride + xx).map(|v| *v as f64);
        let (a, b, c, d) = (
            at(x0, y0)?,
            at(x0 + 1, y0)?,
            at(x0, y0 + 1)?,
            at(x0 + 1, y0 + 1)?,
        );
        Some(a * (1.0 - fx) * (1.0 - fy) + b * fx * (1.0 - fy) + c * (1.0 - fx) * fy + d * fx * fy)
    }
}

/// Tuning of the refinement.
#[derive(Debug, Clone, Copy)]
pub struct EdgeRefineParams {
    /// Bits per marker side (without the border), to know the cell size.
    pub bits: u32,
    /// Part of each side, at either end, left out (rounded corners).
    pub end_margin: f64,
    /// Least contrast between border and margin to trust a profile, grey levels.
    pub min_contrast: f64,
    /// Least points on a side to fit its line.
    pub min_points: usize,
}

impl EdgeRefineParams {
    /// The defaults for a dictionary with `bits` bits a side.
    pub fn new(bits: u32) -> Self {
        Self {
            bits,
            end_margin: 0.15,
            min_contrast: 25.0,
            min_points: 6,
        }
    }
}

/// Most edge samples per side (bounds the work on a huge marker).
const MAX_SAMPLES_PER_SIDE: usize = 64;
/// Profile step, pixels.
const PROFILE_STEP_PX: f64 = 0.25;
/// Most profile samples.
const MAX_PROFILE: usize = 64;

/// Edge points of the four sides, in fixed buffers so refining allocates nothing.
#[derive(Debug, Clone)]
pub struct EdgePoints {
    points: [[(f64, f64); MAX_SAMPLES_PER_SIDE]; 4],
    counts: [usize; 4],
}

impl Default for EdgePoints {
    fn default() -> Self {
        Self {
            points: [[(0.0, 0.0); MAX_SAMPLES_PER_SIDE]; 4],
            counts: [0; 4],
        }
    }
}

impl EdgePoints {
    /// The points found on side `k` (from corner k to corner k+1).
    pub fn side(&self, k: usize) -> &[(f64, f64)] {
        &self.points[k][..self.counts[k]]
    }

    /// Mutable access to side `k`'s points (e.g. to undistort them in place).
    pub fn side_mut(&mut self, k: usize) -> &mut [(f64, f64)] {
        let n = self.counts[k];
        &mut self.points[k][..n]
    }
}

/// Finds edge points along each side of the quadrilateral `corners` (OpenCV's corner order:
/// consecutive corners share a side). Returns false when the marker is too small to refine.
pub fn find_edge_points(
    image: &GrayImage<'_>,
    corners: &[(f64, f64); 4],
    params: &EdgeRefineParams,
    out: &mut EdgePoints,
) -> bool {
    out.counts = [0; 4];
    let centre = corners
        .iter()
        .fold((0.0, 0.0), |a, c| (a.0 + c.0 / 4.0, a.1 + c.1 / 4.0));
    for k in 0..4 {
        let a = corners[k];
        let b = corners[(k + 1) % 4];
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let len = dx.hypot(dy);
        let cell = len / (params.bits as f64 + 2.0);
        if cell < 2.0 {
            return false;
        }
        let d = (dx / len, dy / len);
        // Outward normal: away from the marker's centre.
        let mut n = (-d.1, d.0);
        let mid = ((a.0 + b.0) / 2.0, (a.1 + b.1) / 2.0);
        if n.0 * (mid.0 - centre.0) + n.1 * (mid.1 - centre.1) < 0.0 {
            n = (-n.0, -n.1);
        }
        let reach = (0.8 * cell).clamp(1.5, 8.0);
        let usable = len * (1.0 - 2.0 * params.end_margin);
        let samples = (usable.floor() as usize).clamp(2, MAX_SAMPLES_PER_SIDE);
        for i in 0..samples {
            let s = params.end_margin
                + (1.0 - 2.0 * params.end_margin) * (i as f64 + 0.5) / samples as f64;
            let p = (a.0 + dx * s, a.1 + dy * s);
            if let Some(t) = edge_crossing(image, p, n, reach, params.min_contrast) {
                let count = &mut out.counts[k];
                out.points[k][*count] = (p.0 + n.0 * t, p.1 + n.1 * t);
                *count += 1;
            }
        }
    }
    true
}

/// Offset along `n` (from `p`) where the profile from the dark inside to the bright outside
/// crosses halfway between its two levels, or `None` for a profile without a clean edge.
fn edge_crossing(
    image: &GrayImage<'_>,
    p: (f64, f64),
    n: (f64, f64),
    reach: f64,
    min_contrast: f64,
) -> Option<f64> {
    let steps = ((2.0 * reach / PROFILE_STEP_PX).round() as usize + 1).min(MAX_PROFILE);
    let mut profile = [0.0f64; MAX_PROFILE];
    for (i, v) in profile.iter_mut().enumerate().take(steps) {
        let t = -reach + i as f64 * PROFILE_STEP_PX;
        *v = image.sample(p.0 + n.0 * t, p.1 + n.1 * t)?;
    }
    let profile = &profile[..steps];
    // The two levels are the extremes of the lightly smoothed profile: the middle of the
    // black border and the white margin. (Averaging the profile's ends instead would let the
    // white data bits behind a thin border pull the dark level up under blur, which moves the
    // crossing inwards: exactly the bias this refinement exists to avoid.) Noise pushes the
    // minimum down and the maximum up by the same amount, so their midpoint stays put.
    let smooth = |i: usize| {
        (profile[i.saturating_sub(1)] + profile[i] + profile[(i + 1).min(steps - 1)]) / 3.0
    };
    let (mut i_dark, mut i_bright) = (0, steps - 1);
    for i in 0..steps {
        if smooth(i) < smooth(i_dark) {
            i_dark = i;
        }
        if smooth(i) > smooth(i_bright) {
            i_bright = i;
        }
    }
    let (dark, bright) = (smooth(i_dark), smooth(i_bright));
    if bright - dark < min_contrast || i_dark >= i_bright {
        return None;
    }
    let level = |fraction: f64| dark + (bright - dark) * fraction;
    // Where the profile crosses `value` between samples i and i + 1.
    let crossing_at = |i: usize, value: f64| -> Option<f64> {
        let (v0, v1) = (profile[i], profile[i + 1]);
        if (v0 - value) * (v1 - value) <= 0.0 && v0 != v1 {
            let f = (value - v0) / (v1 - v0);
            Some(-reach + (i as f64 + f) * PROFILE_STEP_PX)
        } else {
            None
        }
    };
    // The half-way crossing between the darkest and the brightest point, nearest the nominal
    // edge.
    let middle = steps / 2;
    let mut best: Option<(usize, f64)> = None;
    for i in i_dark..i_bright {
        if let Some(t) = crossing_at(i, level(0.5))
            && best.is_none_or(|(j, _)| i.abs_diff(middle) < j.abs_diff(middle))
        {
            best = Some((i, t));
        }
    }
    best.map(|(_, t)| t)
}

/// A line `n · x = c` with unit normal `n`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    /// Unit normal.
    pub n: (f64, f64),
    /// Offset.
    pub c: f64,
}

/// Total-least-squares line through `points`, with one round of rejecting points farther than
/// `max(0.5 px, 3 × median residual)`.
pub fn fit_line(points: &[(f64, f64)], min_points: usize) -> Option<Line> {
    let first = tls(points.iter().copied())?;
    let mut residuals = [0.0f64; MAX_SAMPLES_PER_SIDE];
    let count = points.len().min(MAX_SAMPLES_PER_SIDE);
    for (r, p) in residuals.iter_mut().zip(points) {
        *r = (first.n.0 * p.0 + first.n.1 * p.1 - first.c).abs();
    }
    let mut sorted = residuals;
    sorted[..count].sort_by(f64::total_cmp);
    let median = sorted[count / 2];
    let limit = (3.0 * median).max(0.5);
    let kept = points
        .iter()
        .zip(residuals.iter())
        .filter(|(_, r)| **r <= limit)
        .map(|(p, _)| *p);
    if kept.clone().count() < min_points {
        return None;
    }
    tls(kept)
}

fn tls(points: impl Iterator<Item = (f64, f64)> + Clone) -> Option<Line> {
    let n = points.clone().count();
    if n < 2 {
        return None;
    }
    let (sx, sy) = points
        .clone()
        .fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (mx, my) = (sx / n as f64, sy / n as f64);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for (x, y) in points {
        let (u, v) = (x - mx, y - my);
        sxx += u * u;
        sxy += u * v;
        syy += v * v;
    }
    // The normal is the eigenvector of the scatter matrix with the smaller eigenvalue.
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy); // direction of the line
    let nrm = (-angle.sin(), angle.cos());
    Some(Line {
        n: nrm,
        c: nrm.0 * mx + nrm.1 * my,
    })
}

/// Intersection of two lines, or `None` when nearly parallel.
pub fn intersect(a: &Line, b: &Line) -> Option<(f64, f64)> {
    let det = a.n.0 * b.n.1 - a.n.1 * b.n.0;
    if det.abs() < 1e-6 {
        return None;
    }
    Some((
        (a.c * b.n.1 - b.c * a.n.1) / det,
        (a.n.0 * b.c - b.n.0 * a.c) / det,
    ))
}

/// The corners from the four sides' edge points: corner k lies where side k−1 meets side k.
pub fn corners_from_edges(edges: &EdgePoints, min_points: usize) -> Option<[(f64, f64); 4]> {
    let mut lines = [Line {
        n: (0.0, 0.0),
        c: 0.0,
    }; 4];
    for (k, line) in lines.iter_mut().enumerate() {
        *line = fit_line(edges.side(k), min_points)?;
    }
    let mut corners = [(0.0, 0.0); 4];
    for (k, corner) in corners.iter_mut().enumerate() {
        *corner = intersect(&lines[(k + 3) % 4], &lines[k])?;
    }
    Some(corners)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A blurred dark square (by area coverage, 4x4 supersampled, then a 3-tap blur) on a
    /// bright background, with known corners.
    fn render_square(w: usize, h: usize, corners: &[(f64, f64); 4]) -> Vec<u8> {
        let inside = |x: f64, y: f64| -> bool {
            (0..4).all(|k| {
                let a = corners[k];
                let b = corners[(k + 1) % 4];
                (b.0 - a.0) * (y - a.1) - (b.1 - a.1) * (x - a.0) >= 0.0
            })
        };
        let mut img = vec![0.0f64; w * h];
        for y in 0..h {
            for x in 0..w {
                let mut cover = 0.0;
                for sy in 0..4 {
                    for sx in 0..4 {
                        let (px, py) = (
                            x as f64 - 0.375 + sx as f64 * 0.25,
                            y as f64 - 0.375 + sy as f64 * 0.25,
                        );
                        if inside(px, py) {
                            cover += 1.0 / 16.0;
                        }
                    }
                }
                img[y * w + x] = 220.0 - 190.0 * cover;
            }
        }
        let mut out = vec![0u8; w * h];
        for y in 1..h - 1 {
            for x in 1..w - 1 {
                let mut acc = 0.0;
                for (dy, wy) in [(-1i64, 0.25), (0, 0.5), (1, 0.25)] {
                    for (dx, wx) in [(-1i64, 0.25), (0, 0.5), (1, 0.25)] {
                        acc += wx
                            * wy
                            * img[((y as i64 + dy) as usize) * w + (x as i64 + dx) as usize];
                    }
                }
                out[y * w + x] = acc.round() as u8;
            }
        }
        out
    }

    #[test]
    fn recovers_corners_of_a_blurred_tilted_square() {
        // Corners ordered as OpenCV orders a marker's: clockwise in the image (y down).
        let truth = [(40.3, 30.7), (101.9, 37.2), (95.4, 98.6), (33.8, 92.1)];
        let (w, h) = (140, 130);
        let data = render_square(w, h, &truth);
        let image = GrayImage {
            data: &data,
            width: w,
            height: h,
            stride: w,
        };
        // Start from corners 1 px off, as a contour detector gives them.
        let rough = truth.map(|(x, y)| (x + 0.8, y - 0.7));
        let mut edges = EdgePoints::default();
        assert!(find_edge_points(
            &image,
            &rough,
            &EdgeRefineParams::new(4),
            &mut edges
        ));
        for k in 0..4 {
            assert!(
                edges.side(k).len() >= 20,
                "side {k}: {} points",
                edges.side(k).len()
            );
        }
        let refined = corners_from_edges(&edges, 6).expect("four lines");
        for k in 0..4 {
            let err = (refined[k].0 - truth[k].0).hypot(refined[k].1 - truth[k].1);
            assert!(
                err < 0.1,
                "corner {k}: {:?} vs {:?} ({err:.3} px)",
                refined[k],
                truth[k]
            );
        }
    }

    #[test]
    fn line_fit_rejects_an_outlier_and_intersects() {
        let mut pts: Vec<(f64, f64)> = (0..20).map(|i| (i as f64, 2.0 * i as f64 + 1.0)).collect();
        pts[7].1 += 5.0;
        let line = fit_line(&pts, 6).expect("line");
        // y = 2x + 1 → normal ∝ (2, −1), c = −1 after normalising.
        let other = Line {
            n: (1.0, 0.0),
            c: 3.0,
        }; // x = 3
        let (x, y) = intersect(&line, &other).expect("not parallel");
        assert!(
            (x - 3.0).abs() < 1e-9 && (y - 7.0).abs() < 1e-9,
            "({x}, {y})"
        );
        assert!(intersect(&line, &line).is_none());
    }

    #[test]
    fn sampling_is_bilinear_and_bounded() {
        let data = [0u8, 100, 200, 100];
        let img = GrayImage {
            data: &data,
            width: 2,
            height: 2,
            stride: 2,
        };
        assert_eq!(img.sample(0.5, 0.5), Some(100.0));
        assert_eq!(img.sample(0.5, 0.0), Some(50.0));
        assert_eq!(img.sample(1.5, 0.0), None);
        assert_eq!(img.sample(-0.1, 0.0), None);
        assert_eq!(img.sample(f64::NAN, 0.0), None);
    }

    #[test]
    fn too_small_a_marker_is_not_refined() {
        let data = vec![128u8; 64 * 64];
        let img = GrayImage {
            data: &data,
            width: 64,
            height: 64,
            stride: 64,
        };
        let tiny = [(10.0, 10.0), (17.0, 10.0), (17.0, 17.0), (10.0, 17.0)];
        assert!(!find_edge_points(
            &img,
            &tiny,
            &EdgeRefineParams::new(4),
            &mut EdgePoints::default()
        ));
    }
}
