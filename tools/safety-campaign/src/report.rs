//! The campaign's table and summary: per kind of path and speed band, the paths, contacts
//! under motion, late protections, the FDCM latency (p50, p99, max), the smallest true
//! separation while the arm moved, and the task's progress against the no-person baseline
//! (the ratio's p50 and p10); then the progress summary over the kinds in which the person
//! leaves the arm's way again and over the lingering kind.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::lockstep::PathVerdict;

/// One row of the table.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// `kind/target`.
    pub group: String,
    /// The hand-speed band, m/s.
    pub speeds: &'static str,
    /// Paths.
    pub paths: usize,
    /// Paths with a contact under motion.
    pub contacts: usize,
    /// Paths with a late protection.
    pub late: usize,
    /// FDCM latency over every crossing, s: p50, p99, max (None: no crossing).
    pub fdcm_latency_s: Option<[f64; 3]>,
    /// The smallest true separation while the arm moved, m.
    pub min_separation_moving_m: f64,
    /// The task's progress with the person against without (`PathVerdict::progress_ratio`),
    /// p50 and p10 over the row's paths that have one (None: none has).
    pub progress_ratio: Option<[f64; 2]>,
    /// The row's paths without a progress ratio (their baseline made no progress or did not
    /// cover them).
    pub no_progress_ratio: usize,
}

fn band(speed: f64) -> &'static str {
    if speed < 0.6 {
        "0.2-0.6"
    } else if speed < 1.0 {
        "0.6-1.0"
    } else {
        "1.0-1.6"
    }
}

/// The `q`-quantile of sorted `v`.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    glide_report::stats::nearest_rank(sorted, q).unwrap_or(f64::NAN)
}

/// The p50 and p10 of the progress ratios of `verdicts`, and how many had none.
fn progress_ratios(verdicts: &[&PathVerdict]) -> (Option<[f64; 2]>, usize) {
    ratio_quantiles(verdicts, |v| v.progress_ratio)
}

/// The p50 and p10 of `ratio` over `verdicts`, and how many had none.
fn ratio_quantiles(
    verdicts: &[&PathVerdict],
    ratio: impl Fn(&PathVerdict) -> Option<f64>,
) -> (Option<[f64; 2]>, usize) {
    let mut ratios: Vec<f64> = verdicts.iter().filter_map(|v| ratio(v)).collect();
    ratios.sort_by(f64::total_cmp);
    let quantiles = (!ratios.is_empty()).then(|| [quantile(&ratios, 0.5), quantile(&ratios, 0.1)]);
    (quantiles, verdicts.len() - ratios.len())
}

fn row(group: String, speeds: &'static str, verdicts: &[&PathVerdict]) -> Row {
    let (progress_ratio, no_progress_ratio) = progress_ratios(verdicts);
    let mut lat: Vec<f64> = verdicts
        .iter()
        .flat_map(|v| v.fdcm_latencies_s.iter().copied())
        .collect();
    lat.sort_by(f64::total_cmp);
    Row {
        group,
        speeds,
        paths: verdicts.len(),
        contacts: verdicts.iter().filter(|v| v.violated()).count(),
        late: verdicts.iter().filter(|v| v.late_cycles > 0).count(),
        fdcm_latency_s: (!lat.is_empty()).then(|| {
            [
                quantile(&lat, 0.5),
                quantile(&lat, 0.99),
                lat[lat.len() - 1],
            ]
        }),
        min_separation_moving_m: verdicts
            .iter()
            .map(|v| v.min_separation_moving_m)
            .fold(f64::INFINITY, f64::min),
        progress_ratio,
        no_progress_ratio,
    }
}

/// The table: one row per kind/target and speed band, then the total.
pub fn table(verdicts: &[PathVerdict]) -> Vec<Row> {
    let mut groups: BTreeMap<(String, &'static str), Vec<&PathVerdict>> = BTreeMap::new();
    for v in verdicts {
        groups
            .entry((format!("{}/{}", v.kind, v.target), band(v.speed_m_s)))
            .or_default()
            .push(v);
    }
    let mut rows: Vec<Row> = groups
        .into_iter()
        .map(|((g, b), vs)| row(g, b, &vs))
        .collect();
    rows.push(row(
        "all".to_owned(),
        "0.2-1.6",
        &verdicts.iter().collect::<Vec<_>>(),
    ));
    rows
}

/// The table as text.
pub fn format_table(rows: &[Row]) -> String {
    let mut out = String::from(
        "| paths | hand m/s | n | contacts under motion | late protections | FDCM after the true crossing p50 / p99 / max (ms) | min true separation moving (m) | task progress vs no person p50 / p10 |\n|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let lat = r.fdcm_latency_s.map_or("-".to_owned(), |l| {
            format!("{:.0} / {:.0} / {:.0}", l[0] * 1e3, l[1] * 1e3, l[2] * 1e3)
        });
        let min = if r.min_separation_moving_m.is_finite() {
            format!("{:.3}", r.min_separation_moving_m)
        } else {
            "-".to_owned()
        };
        out.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} |\n",
            r.group,
            r.speeds,
            r.paths,
            r.contacts,
            r.late,
            lat,
            min,
            format_ratios(r.progress_ratio, r.no_progress_ratio)
        ));
    }
    out
}

/// `p50 / p10`, and how many paths had no ratio.
fn format_ratios(ratios: Option<[f64; 2]>, missing: usize) -> String {
    let text = ratios.map_or("-".to_owned(), |r| format!("{:.2} / {:.2}", r[0], r[1]));
    if missing > 0 {
        format!("{text} ({missing} without)")
    } else {
        text
    }
}

/// The task's progress over some kinds of path.
#[derive(Debug, Clone, Serialize)]
pub struct ProgressGroup {
    /// What the kinds have in common.
    pub name: &'static str,
    /// The kinds (`PathKind::as_str`).
    pub kinds: &'static [&'static str],
    /// Paths of those kinds.
    pub paths: usize,
    /// The progress ratio's p50 and p10 over those with one.
    pub progress_ratio: Option<[f64; 2]>,
    /// Those without a ratio.
    pub no_progress_ratio: usize,
    /// The ideal stop-and-go arm's ratio (`PathVerdict::ideal_stop_ratio`), p50 and p10 over
    /// those with one (None: none has, e.g. the real runs).
    pub ideal_stop_ratio: Option<[f64; 2]>,
}

/// The progress summary: the kinds in which the person leaves the arm's way again (approach,
/// reach over), where the task should lose only the avoidance's detour and the stops, the
/// lingering kind, where the arm waits beside the hand by design, and each kind on its own.
pub fn progress_summary(verdicts: &[PathVerdict]) -> Vec<ProgressGroup> {
    const GROUPS: [(&str, &[&str]); 4] = [
        (
            "the person leaves the arm's way again",
            &["approach", "reach_over"],
        ),
        ("the person lingers", &["linger"]),
        ("approaches", &["approach"]),
        ("reaches over the arm", &["reach_over"]),
    ];
    GROUPS
        .iter()
        .map(|(name, kinds)| {
            let of: Vec<&PathVerdict> = verdicts
                .iter()
                .filter(|v| kinds.contains(&v.kind))
                .collect();
            let (progress_ratio, no_progress_ratio) = progress_ratios(&of);
            ProgressGroup {
                name,
                kinds,
                paths: of.len(),
                progress_ratio,
                no_progress_ratio,
                ideal_stop_ratio: ratio_quantiles(&of, |v| v.ideal_stop_ratio).0,
            }
        })
        .collect()
}

/// The progress summary as text, one line a group; the ideal stop-and-go arm's ratio beside
/// where there is one.
pub fn format_progress_summary(groups: &[ProgressGroup]) -> String {
    let mut out =
        String::from("task progress with the person against without it, ratio p50 / p10:\n");
    for g in groups {
        let ideal = g.ideal_stop_ratio.map_or(String::new(), |r| {
            format!(" (an ideal stop-and-go arm: {:.2} / {:.2})", r[0], r[1])
        });
        out.push_str(&format!(
            "  {} ({}): {} over {} paths{ideal}\n",
            g.name,
            g.kinds.join(", "),
            format_ratios(g.progress_ratio, g.no_progress_ratio),
            g.paths
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lockstep::no_person;
    use crate::paths::PathKind;

    fn verdict(kind: PathKind, ratio: Option<f64>) -> PathVerdict {
        let mut spec = no_person(10.0, 0);
        spec.kind = kind;
        spec.target = "tool";
        spec.speed_m_s = 0.3;
        let mut v = PathVerdict::new(&spec, 10);
        v.progress_ratio = ratio;
        v
    }

    #[test]
    fn the_progress_ratio_is_summarised_per_row_and_per_kind() {
        // Approaches 0, 0.1, ..., 1.0 (p50 0.5, p10 0.1 by nearest rank) and one without.
        let mut verdicts: Vec<PathVerdict> = (0..=10)
            .map(|i| verdict(PathKind::Approach, Some(0.1 * f64::from(i))))
            .collect();
        verdicts.push(verdict(PathKind::Approach, None));
        verdicts.push(verdict(PathKind::ReachOver, Some(0.0)));
        verdicts.push(verdict(PathKind::Linger, Some(0.25)));
        let rows = table(&verdicts);
        // approach/tool, linger/tool, reach_over/tool, all.
        assert_eq!(rows.len(), 4);
        let approach = &rows[0];
        assert_eq!(approach.group, "approach/tool");
        let [p50, p10] = approach.progress_ratio.expect("ratios");
        assert!(
            (p50 - 0.5).abs() < 1e-12 && (p10 - 0.1).abs() < 1e-12,
            "{approach:?}"
        );
        assert_eq!(approach.no_progress_ratio, 1);
        assert!(format_table(&rows).contains("| 0.50 / 0.10 (1 without) |"));
        let groups = progress_summary(&verdicts);
        let leaves = &groups[0];
        assert_eq!((leaves.paths, leaves.no_progress_ratio), (13, 1));
        // The 12 ratios 0, 0, 0.1, ..., 1.0: p50 0.5, p10 0.
        let [p50, p10] = leaves.progress_ratio.expect("ratios");
        assert!((p50 - 0.5).abs() < 1e-12 && p10 == 0.0, "{leaves:?}");
        assert_eq!(groups[1].progress_ratio, Some([0.25, 0.25]));
        assert!(
            format_progress_summary(&groups)
                .contains("the person lingers (linger): 0.25 / 0.25 over 1 paths")
        );
    }
}
