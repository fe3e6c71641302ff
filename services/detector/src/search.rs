//! Where to look for the hand marker in the next frame: tracking, not searching.
//!
//! After a trusted detection the next frame is searched only in a region around the marker's
//! predicted position (its last position moved on by its image velocity over the elapsed time),
//! whose half-size is the marker's half-side plus `margin_sides` marker sides plus the farthest a
//! hand at `max_hand_speed_m_s` can move the marker's image in that time at the marker's depth.
//! The whole frame is searched at full resolution when there is no track (first frame, marker
//! lost, a pose rejected: the arm is in FDCM then, so the cost matters least), when the region
//! would be most of the frame anyway, and when time went backwards or too much has passed. While
//! tracking, the whole frame is also *swept* at half resolution, one half of it (left or right,
//! overlapping by a quarter of the frame's height) every `whole_frame_period / 2` frames
//! ([`SearchKind::RegionAndSweep`]; the observer runs it after the frame's observation is out,
//! and what it finds applies from the next frame), so each part of the frame is swept within
//! every `whole_frame_period` frames: a second marker with the hand's id, or the reference
//! marker, is seen within that many frames, and acted on one frame later, if its side is at least about twice the detector's smallest
//! (some 20 pixels; a hand marker further than that is beyond the workspace) and at most the
//! overlap (a quarter of the frame's height; nearer than that the hand would hide it). A region in which the marker is not found is followed by a whole-frame search of
//! the same frame ([`SearchKind::WholeAfterRegion`]), so a track is never lost to a wrong
//! prediction.
//!
//! Plain arithmetic, no OpenCV: a NaN pose, a region outside the frame or a frame smaller than
//! the region all fall back to the whole frame.

use ipc_types::SearchKind;

/// The search's parameters (`[detector]` in the workcell file).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchParams {
    /// One whole-frame search at least every this many frames (1: every frame is searched
    /// whole, no tracking).
    pub whole_frame_period: u32,
    /// Room around the marker on each side, in marker sides.
    pub margin_sides: f64,
    /// The fastest a hand moves, m/s: the prediction's uncertainty over the elapsed time.
    pub max_hand_speed_m_s: f64,
}

/// A rectangle of the image, pixels (x, y of the top-left corner; width, height; inside the frame).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Region {
    /// Left column.
    pub x: i32,
    /// Top row.
    pub y: i32,
    /// Width.
    pub width: i32,
    /// Height.
    pub height: i32,
    /// The smallest side, pixels, the tracked marker can have in it: its last side, shrunk by
    /// the farthest a hand can move away in the elapsed time and by half again for a turn. The
    /// detector ignores smaller shapes here (the clutter's small contours cost the most).
    pub min_side_px: u32,
}

/// A half of the frame a sweep covers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Half {
    /// The left half and the overlap.
    Left,
    /// The right half and the overlap.
    Right,
}

impl Half {
    /// The columns `[x0, x1)` of this half in a frame `width` x `height`: the half and a
    /// quarter of the height beyond the middle (x0 even, so half-resolution pixels stay aligned).
    pub fn columns(self, width: u32, height: u32) -> (u32, u32) {
        let overlap = height / 4;
        match self {
            Half::Left => (0, (width / 2 + overlap).min(width)),
            Half::Right => ((width / 2).saturating_sub(overlap) & !1, width),
        }
    }
}

/// Where the next frame is searched.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Plan {
    /// The whole frame.
    Whole,
    /// The hand in this region; with `sweep`, that half of the frame at half resolution too.
    Region {
        /// Where the hand is looked for.
        region: Region,
        /// The half of the frame swept at half resolution, if this frame sweeps.
        sweep: Option<Half>,
    },
}

/// One trusted sighting of the marker.
#[derive(Debug, Clone, Copy)]
struct Sighting {
    t_ns: u64,
    centre_px: (f64, f64),
    side_px: f64,
    depth_m: f64,
}

/// Longest gap a prediction is made over, ns: beyond it the marker may be anywhere.
const MAX_PREDICTION_NS: u64 = 200_000_000;
/// A region covering more than this share of the frame is searched as the whole frame.
const MAX_REGION_SHARE: f64 = 0.5;
/// The share of its (depth-corrected) last side below which the tracked marker is not looked
/// for in its region: room for a turn that foreshortens it.
const MIN_SIDE_SHARE: f64 = 0.5;

/// Plans each frame's search from the marker's last sightings.
#[derive(Debug, Clone)]
pub struct RegionTracker {
    params: SearchParams,
    last: Option<Sighting>,
    previous: Option<Sighting>,
    /// The one before `previous` (for the acceleration).
    before: Option<Sighting>,
    /// Frames since the last whole-frame search or sweep.
    since_whole: u32,
    /// The half the next sweep covers.
    next_half: Half,
}

impl RegionTracker {
    /// A tracker without a track: its first frame is searched whole.
    pub fn new(params: SearchParams) -> Self {
        Self {
            params,
            last: None,
            previous: None,
            before: None,
            since_whole: 0,
            next_half: Half::Left,
        }
    }

    /// The search for a frame of `width` x `height` captured at `t_ns`, through a camera of
    /// focal length `focal_px`.
    pub fn plan(&mut self, t_ns: u64, width: u32, height: u32, focal_px: f64) -> Plan {
        // A half every period / 2 frames: each part of the frame within every period.
        let sweep_every = (self.params.whole_frame_period / 2).max(1);
        let sweep = (self.since_whole + 1 >= sweep_every).then_some(self.next_half);
        let plan = self
            .region(t_ns, width, height, focal_px)
            .map_or(Plan::Whole, |region| Plan::Region { region, sweep });
        match plan {
            Plan::Whole => self.since_whole = 0,
            Plan::Region {
                sweep: Some(half), ..
            } => {
                self.since_whole = 0;
                self.next_half = if half == Half::Left {
                    Half::Right
                } else {
                    Half::Left
                };
            }
            Plan::Region { sweep: None, .. } => self.since_whole += 1,
        }
        plan
    }

    fn region(&self, t_ns: u64, width: u32, height: u32, focal_px: f64) -> Option<Region> {
        let last = self.last?;
        if t_ns < last.t_ns || t_ns - last.t_ns > MAX_PREDICTION_NS {
            return None;
        }
        let dt_s = (t_ns - last.t_ns) as f64 * 1e-9;
        let velocity = self.image_velocity_px_s().unwrap_or((0.0, 0.0));
        let centre = (
            last.centre_px.0 + velocity.0 * dt_s,
            last.centre_px.1 + velocity.1 * dt_s,
        );
        let reach_px = focal_px * self.params.max_hand_speed_m_s * dt_s / last.depth_m;
        let half = last.side_px * (0.5 + self.params.margin_sides) + reach_px;
        if ![centre.0, centre.1, half].iter().all(|v| v.is_finite()) || half <= 0.0 {
            return None;
        }
        let (w, h) = (f64::from(width), f64::from(height));
        let x0 = (centre.0 - half).max(0.0);
        let y0 = (centre.1 - half).max(0.0);
        let x1 = (centre.0 + half).min(w);
        let y1 = (centre.1 + half).min(h);
        // Predicted out of the frame, or too thin to hold the marker: search everywhere.
        if x1 - x0 < last.side_px
            || y1 - y0 < last.side_px
            || (x1 - x0) * (y1 - y0) > MAX_REGION_SHARE * w * h
        {
            return None;
        }
        let receding = last.depth_m / (last.depth_m + self.params.max_hand_speed_m_s * dt_s);
        let min_side_px = (MIN_SIDE_SHARE * last.side_px * receding).floor() as u32;
        let region = Region {
            x: x0.floor() as i32,
            y: y0.floor() as i32,
            width: (x1.ceil() - x0.floor()) as i32,
            height: (y1.ceil() - y0.floor()) as i32,
            min_side_px,
        };
        let inside = region.x >= 0
            && region.y >= 0
            && region.width > 0
            && region.height > 0
            && i64::from(region.x) + i64::from(region.width) <= i64::from(width)
            && i64::from(region.y) + i64::from(region.height) <= i64::from(height);
        inside.then_some(region)
    }

    /// When the marker was last seen, ns (`None` without a track).
    pub fn last_seen_ns(&self) -> Option<u64> {
        self.last.map(|l| l.t_ns)
    }

    /// The marker's image velocity from its last two sightings, pixels per second (`None`
    /// without two sightings close enough in time).
    pub fn image_velocity_px_s(&self) -> Option<(f64, f64)> {
        let last = self.last?;
        let p = self
            .previous
            .filter(|p| last.t_ns > p.t_ns && last.t_ns - p.t_ns <= MAX_PREDICTION_NS)?;
        let span_s = (last.t_ns - p.t_ns) as f64 * 1e-9;
        Some((
            (last.centre_px.0 - p.centre_px.0) / span_s,
            (last.centre_px.1 - p.centre_px.1) / span_s,
        ))
    }

    /// The marker's image velocity at `t_ns`, pixels per second: the last two sightings' velocity
    /// moved on by the acceleration the last three give (a fast reach speeds up by a fifth
    /// within a frame), the change at most that velocity again; without three sightings close
    /// enough in time, the last two's velocity.
    pub fn image_velocity_at_px_s(&self, t_ns: u64) -> Option<(f64, f64)> {
        let v1 = self.image_velocity_px_s()?;
        let (Some(last), Some(p), Some(b)) = (self.last, self.previous, self.before) else {
            return Some(v1);
        };
        if !(p.t_ns > b.t_ns && p.t_ns - b.t_ns <= MAX_PREDICTION_NS && t_ns >= last.t_ns) {
            return Some(v1);
        }
        let span0_s = (p.t_ns - b.t_ns) as f64 * 1e-9;
        let v0 = (
            (p.centre_px.0 - b.centre_px.0) / span0_s,
            (p.centre_px.1 - b.centre_px.1) / span0_s,
        );
        // Each velocity holds at the middle of its span.
        let m1_ns = (last.t_ns / 2 + p.t_ns / 2) as f64;
        let m0_ns = (p.t_ns / 2 + b.t_ns / 2) as f64;
        let dm_s = (m1_ns - m0_ns) * 1e-9;
        let ahead_s = (t_ns as f64 - m1_ns) * 1e-9;
        if dm_s <= 0.0 {
            return Some(v1);
        }
        let change = (
            (v1.0 - v0.0) / dm_s * ahead_s,
            (v1.1 - v0.1) / dm_s * ahead_s,
        );
        let limit = v1.0.hypot(v1.1);
        let size = change.0.hypot(change.1);
        let k = if size > limit && size > 0.0 {
            limit / size
        } else {
            1.0
        };
        let v = (v1.0 + k * change.0, v1.1 + k * change.1);
        (v.0.is_finite() && v.1.is_finite()).then_some(v)
    }

    /// The marker was seen and trusted at `t_ns` with these corners (pixels) at `depth_m` from
    /// the camera. Ignored (the track forgotten) when any number is not finite or not positive.
    pub fn seen(&mut self, t_ns: u64, corners_px: &[(f64, f64); 4], depth_m: f64) {
        let centre_px = centre(corners_px);
        let side_px = (0..4)
            .map(|k| {
                (corners_px[k].0 - corners_px[(k + 1) % 4].0)
                    .hypot(corners_px[k].1 - corners_px[(k + 1) % 4].1)
            })
            .fold(0.0, f64::max);
        if ![centre_px.0, centre_px.1, side_px, depth_m]
            .iter()
            .all(|v| v.is_finite())
            || side_px <= 0.0
            || depth_m <= 0.0
        {
            self.lost();
            return;
        }
        self.before = self.previous;
        self.previous = self.last;
        self.last = Some(Sighting {
            t_ns,
            centre_px,
            side_px,
            depth_m,
        });
    }

    /// No trusted marker in this frame: the next one is searched whole.
    pub fn lost(&mut self) {
        self.last = None;
        self.previous = None;
        self.before = None;
    }
}

/// The mean of a marker's four corners, pixels.
pub fn centre(corners_px: &[(f64, f64); 4]) -> (f64, f64) {
    (
        corners_px.iter().map(|c| c.0).sum::<f64>() / 4.0,
        corners_px.iter().map(|c| c.1).sum::<f64>() / 4.0,
    )
}

/// How the frame was searched, for the observation.
pub fn kind(plan: Plan, fell_back: bool) -> SearchKind {
    match (plan, fell_back) {
        (Plan::Whole, _) => SearchKind::WholeFrame,
        (Plan::Region { .. }, true) => SearchKind::WholeAfterRegion,
        (Plan::Region { sweep: None, .. }, false) => SearchKind::Region,
        (Plan::Region { sweep: Some(_), .. }, false) => SearchKind::RegionAndSweep,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PARAMS: SearchParams = SearchParams {
        whole_frame_period: 10,
        margin_sides: 1.0,
        max_hand_speed_m_s: 2.0,
    };
    const FRAME_NS: u64 = 33_333_333;

    fn square(cx: f64, cy: f64, side: f64) -> [(f64, f64); 4] {
        let h = side / 2.0;
        [
            (cx - h, cy - h),
            (cx + h, cy - h),
            (cx + h, cy + h),
            (cx - h, cy + h),
        ]
    }

    #[test]
    fn a_track_is_searched_in_a_region_ahead_of_the_marker_and_whole_every_period() {
        let mut t = RegionTracker::new(PARAMS);
        assert_eq!(t.plan(0, 1280, 720, 730.0), Plan::Whole);
        // Moving right at 30 px a frame.
        t.seen(0, &square(400.0, 300.0, 60.0), 1.0);
        t.seen(FRAME_NS, &square(430.0, 300.0, 60.0), 1.0);
        let Plan::Region {
            region: r,
            sweep: None,
        } = t.plan(2 * FRAME_NS, 1280, 720, 730.0)
        else {
            panic!("no region")
        };
        let centre = (
            f64::from(r.x) + f64::from(r.width) / 2.0,
            f64::from(r.y) + f64::from(r.height) / 2.0,
        );
        assert!(
            (centre.0 - 460.0).abs() < 1.5 && (centre.1 - 300.0).abs() < 1.5,
            "{r:?}"
        );
        // Half-size: 60 * 1.5 + 730 * 2 m/s * 33 ms / 1 m = 90 + 48.7.
        assert!((f64::from(r.width) / 2.0 - 138.7).abs() < 1.5, "{r:?}");
        // Smallest side: 60 px * 0.5 * 1 m / (1 m + 2 m/s * 33 ms) = 28.1 px.
        assert_eq!(r.min_side_px, 28, "{r:?}");
        let mut plans = vec![];
        for k in 3..25 {
            t.seen((k - 1) * FRAME_NS, &square(460.0, 300.0, 60.0), 1.0);
            plans.push(t.plan(k * FRAME_NS, 1280, 720, 730.0));
        }
        // The plan above was the first region after a whole search: four regions, then one
        // sweeping the left half, four, the right half, ...
        assert!(
            plans.iter().all(|p| matches!(p, Plan::Region { .. })),
            "{plans:?}"
        );
        let sweeps: Vec<(usize, Half)> = plans
            .iter()
            .enumerate()
            .filter_map(|(i, p)| match p {
                Plan::Region { sweep: Some(h), .. } => Some((i, *h)),
                _ => None,
            })
            .collect();
        assert_eq!(
            sweeps,
            vec![
                (3, Half::Left),
                (8, Half::Right),
                (13, Half::Left),
                (18, Half::Right)
            ],
            "{plans:?}"
        );
        // The halves overlap by a quarter of the height and cover the frame.
        assert_eq!(
            (
                Half::Left.columns(1280, 720),
                Half::Right.columns(1280, 720)
            ),
            ((0, 820), (460, 1280))
        );
    }

    #[test]
    fn no_track_a_gap_or_bad_numbers_mean_the_whole_frame() {
        let mut t = RegionTracker::new(PARAMS);
        t.seen(0, &square(400.0, 300.0, 60.0), 1.0);
        assert!(matches!(
            t.plan(FRAME_NS, 1280, 720, 730.0),
            Plan::Region { .. }
        ));
        // Too long since the marker was seen, or time going backwards.
        assert_eq!(t.plan(MAX_PREDICTION_NS + 1, 1280, 720, 730.0), Plan::Whole);
        t.seen(10 * FRAME_NS, &square(400.0, 300.0, 60.0), 1.0);
        assert_eq!(t.plan(FRAME_NS, 1280, 720, 730.0), Plan::Whole);
        // A NaN pose forgets the track.
        t.seen(11 * FRAME_NS, &square(f64::NAN, 300.0, 60.0), 1.0);
        assert_eq!(t.plan(12 * FRAME_NS, 1280, 720, 730.0), Plan::Whole);
        t.seen(12 * FRAME_NS, &square(400.0, 300.0, 60.0), f64::NAN);
        assert_eq!(t.plan(13 * FRAME_NS, 1280, 720, 730.0), Plan::Whole);
        // Lost.
        t.seen(13 * FRAME_NS, &square(400.0, 300.0, 60.0), 1.0);
        t.lost();
        assert_eq!(t.plan(14 * FRAME_NS, 1280, 720, 730.0), Plan::Whole);
    }

    #[test]
    fn regions_stay_inside_the_frame_or_become_the_whole_frame() {
        let mut t = RegionTracker::new(PARAMS);
        // At the corner: clipped to the frame.
        t.seen(0, &square(20.0, 20.0, 30.0), 1.0);
        let Plan::Region { region: r, .. } = t.plan(FRAME_NS, 1280, 720, 730.0) else {
            panic!("no region")
        };
        assert!(
            r.x == 0 && r.y == 0 && r.width > 30 && r.height > 30,
            "{r:?}"
        );
        // Predicted outside the frame.
        t.seen(0, &square(-500.0, 300.0, 30.0), 1.0);
        assert_eq!(t.plan(FRAME_NS, 1280, 720, 730.0), Plan::Whole);
        // A frame smaller than the region, or a marker filling most of it.
        t.seen(0, &square(100.0, 100.0, 150.0), 0.3);
        assert_eq!(t.plan(FRAME_NS, 320, 240, 180.0), Plan::Whole);
        // Every frame swept when the period is 1.
        let mut every = RegionTracker::new(SearchParams {
            whole_frame_period: 1,
            ..PARAMS
        });
        every.seen(0, &square(400.0, 300.0, 60.0), 1.0);
        assert!(matches!(
            every.plan(FRAME_NS, 1280, 720, 730.0),
            Plan::Region {
                sweep: Some(Half::Left),
                ..
            }
        ));
        assert_eq!(kind(Plan::Whole, true), SearchKind::WholeFrame);
        assert_eq!(
            kind(
                Plan::Region {
                    region: r,
                    sweep: Some(Half::Right)
                },
                true
            ),
            SearchKind::WholeAfterRegion
        );
        assert_eq!(
            kind(
                Plan::Region {
                    region: r,
                    sweep: Some(Half::Right)
                },
                false
            ),
            SearchKind::RegionAndSweep
        );
    }
}
