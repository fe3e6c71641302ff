//! Capsules (a segment swept by a sphere) and the closest points between two of them.
//!
//! The segment–segment closest points follow the classic clamped parametric solution
//! (Ericson, *Real-Time Collision Detection*, §5.1.9): minimise `|P(s) − Q(t)|²` over
//! `s, t ∈ [0, 1]`, handling degenerate (point) segments and parallel segments explicitly.

use nalgebra::Vector3;

/// Below this squared length (m²) a segment is treated as a point.
const DEGENERATE_M2: f64 = 1e-18;

/// A segment `a → b` swept by a sphere of `radius_m`; base frame, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    /// One end of the centre line.
    pub a: Vector3<f64>,
    /// The other end.
    pub b: Vector3<f64>,
    /// Radius around the centre line, metres.
    pub radius_m: f64,
}

impl Capsule {
    /// A capsule from `a` to `b` with `radius_m`.
    pub fn new(a: Vector3<f64>, b: Vector3<f64>, radius_m: f64) -> Self {
        Self { a, b, radius_m }
    }

    /// True when every coordinate and the radius are finite.
    pub fn is_finite(&self) -> bool {
        self.a.iter().chain(self.b.iter()).all(|v| v.is_finite()) && self.radius_m.is_finite()
    }
}

/// The closest points of two segments.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentPoints {
    /// Parameter on the first segment, in [0, 1].
    pub s: f64,
    /// Parameter on the second segment, in [0, 1].
    pub t: f64,
    /// The closest point on the first segment.
    pub on_first: Vector3<f64>,
    /// The closest point on the second segment.
    pub on_second: Vector3<f64>,
}

impl SegmentPoints {
    /// Distance between the two centre lines, metres.
    pub fn distance_m(&self) -> f64 {
        (self.on_second - self.on_first).norm()
    }
}

/// Closest points of segments `p1 → q1` and `p2 → q2`.
pub fn closest_points_segments(
    p1: Vector3<f64>,
    q1: Vector3<f64>,
    p2: Vector3<f64>,
    q2: Vector3<f64>,
) -> SegmentPoints {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.norm_squared();
    let e = d2.norm_squared();
    let f = d2.dot(&r);
    let (s, t) = if a <= DEGENERATE_M2 && e <= DEGENERATE_M2 {
        (0.0, 0.0)
    } else if a <= DEGENERATE_M2 {
        (0.0, (f / e).clamp(0.0, 1.0))
    } else {
        let c = d1.dot(&r);
        if e <= DEGENERATE_M2 {
            ((-c / a).clamp(0.0, 1.0), 0.0)
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            // Parallel segments (denom ≈ 0): any s works; take 0 and let t follow.
            let mut s = if denom > 1e-12 * a * e {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t = (b * s + f) / e;
            if t < 0.0 {
                t = 0.0;
                s = (-c / a).clamp(0.0, 1.0);
            } else if t > 1.0 {
                t = 1.0;
                s = ((b - c) / a).clamp(0.0, 1.0);
            }
            (s, t)
        }
    };
    SegmentPoints {
        s,
        t,
        on_first: p1 + d1 * s,
        on_second: p2 + d2 * t,
    }
}

/// The separation of two capsules: the distance between their surfaces (negative when they
/// overlap) and the closest point of each surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CapsuleGap {
    /// Surface-to-surface distance, metres; `centre distance − r1 − r2`.
    pub separation_m: f64,
    /// The closest point on the first capsule's surface (its centre line's point when they
    /// overlap), base frame.
    pub on_first: Vector3<f64>,
    /// The closest point on the second capsule's surface (likewise).
    pub on_second: Vector3<f64>,
    /// Unit vector from the second capsule toward the first along the closest line (zero when
    /// the centre lines meet).
    pub normal: Vector3<f64>,
}

/// The gap between two capsules.
pub fn capsule_gap(first: &Capsule, second: &Capsule) -> CapsuleGap {
    let p = closest_points_segments(first.a, first.b, second.a, second.b);
    let centre = p.on_first - p.on_second;
    let d = centre.norm();
    let normal = if d > 1e-12 {
        centre / d
    } else {
        Vector3::zeros()
    };
    let separation_m = d - first.radius_m - second.radius_m;
    if separation_m < 0.0 {
        return CapsuleGap {
            separation_m,
            on_first: p.on_first,
            on_second: p.on_second,
            normal,
        };
    }
    CapsuleGap {
        separation_m,
        on_first: p.on_first - normal * first.radius_m,
        on_second: p.on_second + normal * second.radius_m,
        normal,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z)
    }

    #[test]
    fn crossing_segments() {
        // x axis from (−1,0,0) to (1,0,0) and a y-parallel segment at z = 0.5 crossing above
        // it at x = 0.25: closest points (0.25,0,0) and (0.25,0,0.5), distance 0.5.
        let p = closest_points_segments(
            v(-1.0, 0.0, 0.0),
            v(1.0, 0.0, 0.0),
            v(0.25, -1.0, 0.5),
            v(0.25, 1.0, 0.5),
        );
        assert!(
            (p.s - 0.625).abs() < 1e-12 && (p.t - 0.5).abs() < 1e-12,
            "{p:?}"
        );
        assert!((p.distance_m() - 0.5).abs() < 1e-12);
        // Capsules of radius 0.1 and 0.15: 0.5 − 0.25 = 0.25 between surfaces, the surface
        // points 0.1 above and 0.15 below.
        let g = capsule_gap(
            &Capsule::new(v(-1.0, 0.0, 0.0), v(1.0, 0.0, 0.0), 0.1),
            &Capsule::new(v(0.25, -1.0, 0.5), v(0.25, 1.0, 0.5), 0.15),
        );
        assert!((g.separation_m - 0.25).abs() < 1e-12);
        assert!(
            (g.on_first - v(0.25, 0.0, 0.1)).norm() < 1e-12
                && (g.on_second - v(0.25, 0.0, 0.35)).norm() < 1e-12,
            "{g:?}"
        );
        assert!((g.normal - v(0.0, 0.0, -1.0)).norm() < 1e-12);
    }

    #[test]
    fn parallel_segments() {
        // Two parallel segments 0.3 apart overlapping over x ∈ [0.5, 1]: distance 0.3,
        // whichever pair is chosen.
        let p = closest_points_segments(
            v(0.0, 0.0, 0.0),
            v(1.0, 0.0, 0.0),
            v(0.5, 0.3, 0.0),
            v(2.0, 0.3, 0.0),
        );
        assert!((p.distance_m() - 0.3).abs() < 1e-12, "{p:?}");
        // Parallel and not overlapping: end to end, (1,0,0) to (1.5,0.3,0): √(0.25+0.09).
        let p = closest_points_segments(
            v(0.0, 0.0, 0.0),
            v(1.0, 0.0, 0.0),
            v(1.5, 0.3, 0.0),
            v(2.5, 0.3, 0.0),
        );
        assert!(
            (p.distance_m() - (0.25f64 + 0.09).sqrt()).abs() < 1e-12,
            "{p:?}"
        );
        assert!(
            (p.on_first - v(1.0, 0.0, 0.0)).norm() < 1e-12
                && (p.on_second - v(1.5, 0.3, 0.0)).norm() < 1e-12
        );
        // Anti-parallel, collinear, apart: gap 0.5 along the line.
        let p = closest_points_segments(
            v(0.0, 0.0, 0.0),
            v(1.0, 0.0, 0.0),
            v(2.5, 0.0, 0.0),
            v(1.5, 0.0, 0.0),
        );
        assert!((p.distance_m() - 0.5).abs() < 1e-12, "{p:?}");
    }

    #[test]
    fn touching_and_overlapping_capsules() {
        // Centre lines 0.2 apart, radii 0.1 each: touching, separation 0.
        let a = Capsule::new(v(0.0, 0.0, 0.0), v(0.0, 0.0, 1.0), 0.1);
        let b = Capsule::new(v(0.2, -1.0, 0.5), v(0.2, 1.0, 0.5), 0.1);
        let g = capsule_gap(&a, &b);
        assert!(g.separation_m.abs() < 1e-12, "{g:?}");
        // Intersecting centre lines: −(r1 + r2), normal undefined (zero).
        let c = Capsule::new(v(-1.0, 0.0, 0.5), v(1.0, 0.0, 0.5), 0.05);
        let g = capsule_gap(&a, &c);
        assert!(
            (g.separation_m + 0.15).abs() < 1e-12 && g.normal == Vector3::zeros(),
            "{g:?}"
        );
    }

    #[test]
    fn degenerate_segments() {
        // Point to point.
        let p = closest_points_segments(
            v(1.0, 2.0, 3.0),
            v(1.0, 2.0, 3.0),
            v(1.0, 2.0, 4.0),
            v(1.0, 2.0, 4.0),
        );
        assert!((p.distance_m() - 1.0).abs() < 1e-12);
        // Point to segment: (0.3, 1, 0) above the x-axis segment [0, 1]: foot at (0.3, 0, 0).
        let p = closest_points_segments(
            v(0.3, 1.0, 0.0),
            v(0.3, 1.0, 0.0),
            v(0.0, 0.0, 0.0),
            v(1.0, 0.0, 0.0),
        );
        assert!(
            (p.t - 0.3).abs() < 1e-12 && (p.distance_m() - 1.0).abs() < 1e-12,
            "{p:?}"
        );
        // Segment to point beyond its end: clamped to the end.
        let p = closest_points_segments(
            v(0.0, 0.0, 0.0),
            v(1.0, 0.0, 0.0),
            v(2.0, 0.0, 0.0),
            v(2.0, 0.0, 0.0),
        );
        assert!((p.s - 1.0).abs() < 1e-12 && (p.distance_m() - 1.0).abs() < 1e-12);
        // A sphere (point capsule) against a capsule: 1 − 0.2 − 0.3 = 0.5.
        let g = capsule_gap(
            &Capsule::new(v(0.3, 1.0, 0.0), v(0.3, 1.0, 0.0), 0.2),
            &Capsule::new(v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0), 0.3),
        );
        assert!((g.separation_m - 0.5).abs() < 1e-12);
    }

    #[test]
    fn agrees_with_brute_force_on_random_pairs() {
        let mut seed = 7u64;
        let mut r = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..200 {
            let (p1, q1, p2, q2) = (
                v(r(), r(), r()),
                v(r(), r(), r()),
                v(r(), r(), r()),
                v(r(), r(), r()),
            );
            let p = closest_points_segments(p1, q1, p2, q2);
            let mut best = f64::INFINITY;
            for i in 0..=200 {
                for j in 0..=200 {
                    let (s, t) = (i as f64 / 200.0, j as f64 / 200.0);
                    best = best.min(((p1 + (q1 - p1) * s) - (p2 + (q2 - p2) * t)).norm());
                }
            }
            assert!(
                p.distance_m() <= best + 1e-12,
                "{p:?} vs brute force {best}"
            );
            assert!(best - p.distance_m() < 0.02, "{p:?} vs brute force {best}");
        }
    }
}
