//! One cycle of separation monitoring: the arm's capsules at the measured joints, the person's
//! from the newest trusted observation (followed by the velocity filter and predicted to the
//! moment a command takes effect), their minimum distance with its closest points and links,
//! `S_p`, the FDCM threshold `max(d_ACT, S_p)` and the speed scale. Pure: the caller passes
//! the clock and the trusted inputs in; the mode machine decides what they mean.

use nalgebra::{UnitQuaternion, Vector3, Vector6};

use crate::arm::{ArmBody, ArmCapsules, ArmLink};
use crate::geometry::capsule_gap;
use crate::person::{PersonCapsules, PersonParams, PersonPart, forearm_axis, person_capsules};
use crate::ssm::{
    HandFilter, LatencyWindow, OnsetLimit, SpInputs, SpTerms, SsmParams, protective_distance,
};

/// The closest pair of the arm's and the person's capsules.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Separation {
    /// Surface to surface, metres (≤ 0: touching).
    pub separation_m: f64,
    /// The arm's closest point, base frame, metres.
    pub arm_point_base_m: Vector3<f64>,
    /// The person's closest point, base frame, metres.
    pub person_point_base_m: Vector3<f64>,
    /// Unit vector from the person toward the arm along the closest line (zero when the
    /// centre lines meet).
    pub normal_base: Vector3<f64>,
    /// The arm's capsule.
    pub arm_link: ArmLink,
    /// The person's capsule.
    pub person_part: PersonPart,
}

/// The minimum separation over every pair of capsules.
pub fn min_separation(arm: &ArmCapsules, person: &PersonCapsules) -> Separation {
    let mut best: Option<Separation> = None;
    for (link, a) in ArmLink::ALL.into_iter().zip(arm.capsules.iter()) {
        for (part, p) in person.parts() {
            let g = capsule_gap(a, &p);
            if best.is_none_or(|b| g.separation_m < b.separation_m) {
                best = Some(Separation {
                    separation_m: g.separation_m,
                    arm_point_base_m: g.on_first,
                    person_point_base_m: g.on_second,
                    normal_base: g.normal,
                    arm_link: link,
                    person_part: part,
                });
            }
        }
    }
    // Nine arm capsules and two person capsules: never empty.
    best.unwrap_or(Separation {
        separation_m: f64::NEG_INFINITY,
        arm_point_base_m: Vector3::zeros(),
        person_point_base_m: Vector3::zeros(),
        normal_base: Vector3::zeros(),
        arm_link: ArmLink::Base,
        person_part: PersonPart::Hand,
    })
}

/// The fixed facts of the workcell the monitor needs beyond its own parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MonitorModel {
    /// The arm's body.
    pub arm: ArmBody,
    /// `[separation.person]`.
    pub person: PersonParams,
    /// `[separation.ssm]`.
    pub ssm: SsmParams,
    /// `d_ACT`, the paper's FDCM floor, metres.
    pub d_act_m: f64,
    /// The camera's frame period, seconds.
    pub frame_period_s: f64,
    /// The controller's cycle, seconds.
    pub cycle_s: f64,
    /// The robot program's stopj deceleration, rad/s².
    pub stop_decel_rad_s2: f64,
}

impl MonitorModel {
    /// How fast the arm may move near a hand that could set off at once ([`OnsetLimit`]).
    pub fn onset_limit(&self) -> OnsetLimit {
        OnsetLimit::new(&self.ssm, self.stop_decel_rad_s2)
    }
}

/// A trusted hand observation, reduced to what the person model needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandSample {
    /// Its frame's capture time, ns.
    pub capture_ns: u64,
    /// The marker's centre, base frame, metres.
    pub marker_base_m: Vector3<f64>,
    /// The marker's rotation (marker → base) had both servos been centred.
    pub centred_rotation_base: UnitQuaternion<f64>,
    /// The person model's margin for this observation (`Z_d`), metres.
    pub margin_m: f64,
}

/// One cycle's assessment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Assessment {
    /// The smaller of the separation from the newest observation and from the hand predicted
    /// to the moment a command takes effect.
    pub separation: Separation,
    /// `S_p`, term by term.
    pub terms: SpTerms,
    /// `max(d_ACT, S_p)`, metres.
    pub fdcm_threshold_m: f64,
    /// Speed scale in [0, 1]: 0 at the threshold, 1 from `slow_band_m` above it.
    pub speed_scale: f64,
    /// The hand's filtered velocity, base frame, m/s.
    pub hand_velocity_base_m_s: Vector3<f64>,
    /// True when no joint moves faster than `still_joint_speed_rad_s`.
    pub arm_still: bool,
    /// The latency behind `T_r` was measured (false: `max_reaction_s` stands in).
    pub latency_measured: bool,
    /// The newest measured latency exceeds `max_reaction_s`: the thresholds no longer hold.
    /// (An earlier long one still in the window widens `T_r` instead.)
    pub latency_too_long: bool,
    /// The newest measured capture → command latency, s (None: none measured yet).
    pub latest_latency_s: Option<f64>,
}

/// The separation monitor's state across cycles: the hand's filter and the latency window.
#[derive(Debug, Clone)]
pub struct SeparationMonitor {
    model: MonitorModel,
    filter: HandFilter,
    latency: LatencyWindow,
    sample: Option<HandSample>,
}

impl SeparationMonitor {
    /// A monitor with no hand and no latency measured yet.
    pub fn new(model: MonitorModel) -> Self {
        let filter = HandFilter::new(model.ssm.position_noise_m, model.ssm.accel_noise_m_s2);
        let latency = LatencyWindow::new(model.ssm.latency_window_s);
        Self {
            model,
            filter,
            latency,
            sample: None,
        }
    }

    /// The model in force.
    pub fn model(&self) -> &MonitorModel {
        &self.model
    }

    /// Folds in a new trusted observation (call once per observation).
    pub fn observe_hand(&mut self, sample: HandSample) {
        self.filter.update(sample.capture_ns, sample.marker_base_m);
        self.sample = Some(sample);
    }

    /// The hand is lost (or untrusted): forget it and its speed.
    pub fn lose_hand(&mut self) {
        self.filter.reset();
        self.sample = None;
    }

    /// Records a measured capture → command latency, seconds.
    pub fn observe_latency(&mut self, now_ns: u64, latency_s: f64) {
        self.latency.record(now_ns, latency_s);
    }

    /// The person's capsules at the newest observation, if a hand is held.
    pub fn person(&self) -> Option<PersonCapsules> {
        let s = self.sample?;
        let axis = forearm_axis(
            &self.model.person,
            s.marker_base_m,
            &s.centred_rotation_base,
        );
        Some(person_capsules(&self.model.person, &axis, s.margin_m))
    }

    /// The assessment at `now_ns` for the arm at `q_rad` moving at `qd_rad_s` (both
    /// measured and trusted), if a hand is held.
    pub fn assess(&self, now_ns: u64, q_rad: &[f64; 6], qd_rad_s: &[f64; 6]) -> Option<Assessment> {
        self.assess_coasting(now_ns, q_rad, qd_rad_s, 0.0)
    }

    /// [`Self::assess`] while the newest observation said the marker was not found and the
    /// one before it still stands in (`coast_s`: how much older it is than the lost one, s):
    /// the reaction time of `S_p` grows by it, and the hand's speed toward the arm is taken as
    /// at least `ssm.onset_hand_speed_m_s` (ISO/TS 15066's 1.6 m/s for a person whose speed is
    /// not monitored): what the person did since was not seen, and a frame lost to motion blur
    /// is a fast hand's.
    pub fn assess_coasting(
        &self,
        now_ns: u64,
        q_rad: &[f64; 6],
        qd_rad_s: &[f64; 6],
        coast_s: f64,
    ) -> Option<Assessment> {
        let m = &self.model;
        let sample = self.sample?;
        let estimate = self.filter.estimate()?;
        let person = self.person()?;
        let arm = m.arm.capsules(q_rad);
        let measured = min_separation(&arm, &person);

        let measured_latency = self.latency.max_s(now_ns);
        let latency_s = measured_latency.unwrap_or(m.ssm.max_reaction_s);
        let reaction_s = m.frame_period_s + latency_s + m.cycle_s + coast_s.max(0.0);

        // Where the hand will be when a command sent now takes effect: from its frame's
        // capture, through the reaction, on its filtered velocity.
        let v_hand = estimate.velocity_base_m_s;
        let ahead_s = now_ns.saturating_sub(sample.capture_ns) as f64 * 1e-9 + m.cycle_s;
        let predicted = min_separation(&arm, &person.translated(v_hand * ahead_s));
        let separation = if predicted.separation_m < measured.separation_m {
            predicted
        } else {
            measured
        };

        let jacobian =
            m.arm
                .point_jacobian(q_rad, separation.arm_link, &separation.arm_point_base_m);
        let v_arm = jacobian * Vector6::from(*qd_rad_s);
        let n = separation.normal_base;
        let terms = protective_distance(
            &m.ssm,
            m.stop_decel_rad_s2,
            &SpInputs {
                // A bridged frame: the person unseen is taken at the unmonitored speed.
                hand_speed_toward_m_s: if coast_s > 0.0 {
                    v_hand.dot(&n).max(m.ssm.onset_hand_speed_m_s)
                } else {
                    v_hand.dot(&n)
                },
                arm_speed_toward_m_s: -v_arm.dot(&n),
                reaction_s,
                qd_rad_s: *qd_rad_s,
                point_jacobian: jacobian,
                separation_m: separation.separation_m,
                margin_m: sample.margin_m,
            },
        );
        let fdcm_threshold_m = m.d_act_m.max(terms.s_p_m);
        let speed_scale = if m.ssm.slow_band_m > 0.0 {
            ((separation.separation_m - fdcm_threshold_m) / m.ssm.slow_band_m).clamp(0.0, 1.0)
        } else if separation.separation_m > fdcm_threshold_m {
            1.0
        } else {
            0.0
        };
        Some(Assessment {
            separation,
            terms,
            fdcm_threshold_m,
            speed_scale,
            hand_velocity_base_m_s: v_hand,
            arm_still: qd_rad_s
                .iter()
                .all(|v| v.abs() <= m.ssm.still_joint_speed_rad_s),
            latency_measured: measured_latency.is_some(),
            latency_too_long: self
                .latency
                .latest_s()
                .is_some_and(|l| l > m.ssm.max_reaction_s),
            latest_latency_s: self.latency.latest_s(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::tests::params as arm_params;
    use crate::person::tests::params as person_params;
    use crate::ssm::tests::params as ssm_params;
    use glide_ur10::{LinkOffsets, Ur10, home_q};

    fn model() -> MonitorModel {
        MonitorModel {
            arm: ArmBody::new(Ur10::cb3(), LinkOffsets::ur10_cb3(), arm_params()),
            person: person_params(),
            ssm: ssm_params(),
            d_act_m: 0.10,
            frame_period_s: 1.0 / 30.0,
            cycle_s: 0.002,
            stop_decel_rad_s2: 4.0,
        }
    }

    /// A marker whose servo-centred frame puts the forearm along `axis_base` (elbow → hand)
    /// with its face's normal along `normal_base`.
    fn rotation(axis_base: Vector3<f64>, normal_base: Vector3<f64>) -> UnitQuaternion<f64> {
        // forearm_axis_marker = −x, so marker x = −axis; z = normal; y = z × x.
        let x = -axis_base.normalize();
        let z = normal_base.normalize();
        let y = z.cross(&x);
        UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_basis_unchecked(&[x, y, z]))
    }

    #[test]
    fn a_forearm_over_the_elbow_is_seen_at_the_elbow() {
        // At home (CB3) the elbow is at (0, ≈−0.13, 0.7393). A horizontal forearm along y,
        // 0.25 m above the elbow's axis, is closest to the upper arm / elbow, far from the
        // tool: the TCP distance would say 0.5 m and more.
        let mut mon = SeparationMonitor::new(model());
        let elbow = Vector3::new(0.0, -0.1, 0.1273 + 0.612);
        let marker = elbow + Vector3::new(0.0, 0.0, 0.25 + 0.07);
        mon.observe_hand(HandSample {
            capture_ns: 1_000_000_000,
            marker_base_m: marker,
            centred_rotation_base: rotation(Vector3::y(), Vector3::z()),
            margin_m: 0.02,
        });
        let a = mon
            .assess(1_000_000_000, &home_q(), &[0.0; 6])
            .unwrap_or_else(|| panic!("no assessment"));
        assert!(
            matches!(
                a.separation.arm_link,
                ArmLink::UpperArm | ArmLink::Elbow | ArmLink::Forearm
            ),
            "{:?}",
            a.separation
        );
        // Axis 0.25 m above the elbow's centre line: 0.25 − 0.065 (elbow) − 0.045 − 0.02.
        assert!(
            (a.separation.separation_m - (0.25 - 0.065 - 0.045 - 0.02)).abs() < 0.01,
            "{:?}",
            a.separation
        );
        let tcp = Ur10::cb3().forward(&home_q()).translation.vector;
        assert!((tcp - marker).norm() > 0.6);
        // Arm at rest, hand still: S_p below d_ACT, so the threshold is the paper's.
        assert!(
            a.terms.s_p_m < 0.10 && a.fdcm_threshold_m == 0.10,
            "{:?}",
            a.terms
        );
        assert!(a.arm_still && !a.latency_measured);
    }

    #[test]
    fn a_fast_hand_raises_the_threshold_and_the_prediction_closes_the_gap() {
        // The hand comes down toward the elbow at 1 m/s, seen at 30 Hz.
        let mut mon = SeparationMonitor::new(model());
        let elbow = Vector3::new(0.0, -0.1, 0.1273 + 0.612);
        let r = rotation(Vector3::y(), Vector3::z());
        let mut t_ns = 1_000_000_000u64;
        for k in 0..10 {
            let z = 0.6 - k as f64 / 30.0;
            t_ns = 1_000_000_000 + k * 33_333_333;
            mon.observe_hand(HandSample {
                capture_ns: t_ns,
                marker_base_m: elbow + Vector3::new(0.0, 0.0, z),
                centred_rotation_base: r,
                margin_m: 0.02,
            });
        }
        mon.observe_latency(t_ns, 0.02);
        let now = t_ns + 20_000_000;
        let a = mon
            .assess(now, &home_q(), &[0.0; 6])
            .unwrap_or_else(|| panic!("no assessment"));
        assert!(
            (a.hand_velocity_base_m_s.z + 1.0).abs() < 0.05,
            "{:?}",
            a.hand_velocity_base_m_s
        );
        // v_h ≈ 1 m/s, T_r = 1/30 + 0.02 + 0.002, T_s = 0.024: S_h ≈ 0.079; S_p ≈ 0.089 + …
        assert!(
            a.latency_measured && (a.terms.t_r_s - (1.0 / 30.0 + 0.022)).abs() < 1e-9,
            "{:?}",
            a.terms
        );
        assert!((a.terms.v_h_m_s - 1.0).abs() < 0.05, "{:?}", a.terms);
        // The prediction: 22 ms ahead at 1 m/s, 2.2 cm closer than the last frame shows.
        let seen = min_separation(
            &mon.model().arm.capsules(&home_q()),
            &mon.person().unwrap_or_else(|| panic!("no person")),
        );
        assert!(
            (seen.separation_m - a.separation.separation_m - 0.022).abs() < 0.003,
            "{seen:?} vs {:?}",
            a.separation
        );
        // Too long a measured latency is flagged while it is the newest; after a short one it
        // only widens T_r for the window.
        mon.observe_latency(now, 0.5);
        assert!(
            mon.assess(now, &home_q(), &[0.0; 6])
                .is_some_and(|a| a.latency_too_long)
        );
        mon.observe_latency(now + 1, 0.02);
        let a = mon
            .assess(now + 1, &home_q(), &[0.0; 6])
            .unwrap_or_else(|| panic!("no assessment"));
        assert!(
            !a.latency_too_long && (a.terms.t_r_s - (1.0 / 30.0 + 0.5 + 0.002)).abs() < 1e-9,
            "{:?}",
            a.terms
        );
    }

    #[test]
    fn the_speed_scale_ramps_over_the_band() {
        let mut mon = SeparationMonitor::new(model());
        let tcp = Ur10::cb3().forward(&home_q()).translation.vector;
        let r = rotation(Vector3::y(), Vector3::z());
        // The hand's capsule below the tool's end at decreasing heights; arm still.
        let mut last = 2.0;
        for (k, gap) in [0.40, 0.30, 0.20, 0.15, 0.10].into_iter().enumerate() {
            mon.lose_hand();
            // Hand axis 0.07 below the marker; the tool's capsule (radius 0.05) ends at the TCP.
            let marker = tcp - Vector3::new(0.0, 0.0, gap + 0.05 + 0.05 + 0.02 - 0.07);
            mon.observe_hand(HandSample {
                capture_ns: 1_000_000_000 + k as u64,
                marker_base_m: marker,
                centred_rotation_base: r,
                margin_m: 0.02,
            });
            let a = mon
                .assess(1_000_000_000 + k as u64, &home_q(), &[0.0; 6])
                .unwrap_or_else(|| panic!("no assessment"));
            assert!(a.speed_scale <= last, "{gap}: {a:?}");
            let expected =
                ((a.separation.separation_m - a.fdcm_threshold_m) / 0.15).clamp(0.0, 1.0);
            assert!((a.speed_scale - expected).abs() < 1e-12);
            last = a.speed_scale;
        }
        assert!(last < 0.05, "{last}");
    }

    #[test]
    fn the_paper_s_d_act_covers_a_still_hand_at_the_paper_s_speed() {
        // 0.2 m/s, reaction at its 0.15 s bound plus a frame and a cycle, a point 0.3 m from
        // its joint's axis: 0.2·(1/30 + 0.152) + 0.2·(0.024 + 0.0833) + 0.01 ≈ 0.068 m.
        let m = model();
        let t = crate::ssm::still_hand_protective_distance(
            &m.ssm,
            m.stop_decel_rad_s2,
            m.frame_period_s,
            m.cycle_s,
            0.2,
        );
        assert!(
            (t.s_p_m
                - (0.2 * (1.0 / 30.0 + 0.152) + 0.2 * (0.024 + (0.2 / 0.3) / 4.0 / 2.0) + 0.01))
                .abs()
                < 1e-9,
            "{t:?}"
        );
        assert!(t.s_p_m < 0.10);
    }
}
