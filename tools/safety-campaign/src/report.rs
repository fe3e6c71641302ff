//! The campaign's table and summary: per kind of path and speed band, the paths, contacts
//! under motion, late protections, the FDCM latency (p50, p99, max) and the smallest true
//! separation while the arm moved.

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

fn row(group: String, speeds: &'static str, verdicts: &[&PathVerdict]) -> Row {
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
        "| paths | hand m/s | n | contacts under motion | late protections | FDCM after the true crossing p50 / p99 / max (ms) | min true separation moving (m) |\n|---|---|---|---|---|---|---|\n",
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
            "| {} | {} | {} | {} | {} | {} | {} |\n",
            r.group, r.speeds, r.paths, r.contacts, r.late, lat, min
        ));
    }
    out
}
