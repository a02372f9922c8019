//! The markdown table of a campaign (table.md): one line per cell, the swept value
//! first if there is a sweep, then the estimator, its particles (– for a baseline),
//! the errors as µ ± σ, update time, lock, wrong-lock and trust figures, verdict.

use crate::aggregate::CellSummary;
use crate::io::CampaignInfo;
use std::fmt::Write as _;

fn fmt_pm(m: Option<f64>, s: Option<f64>, digits: usize) -> String {
    match (m, s) {
        (Some(m), Some(s)) => format!("{m:.digits$} ± {s:.digits$}"),
        (Some(m), None) => format!("{m:.digits$}"),
        _ => "–".into(),
    }
}

fn fmt_o(v: Option<f64>, digits: usize) -> String {
    v.map(|v| format!("{v:.digits$}"))
        .unwrap_or_else(|| "–".into())
}

/// The table of `cells`, with a title and legend from `info`.
pub fn table_md(info: &CampaignInfo, cells: &[CellSummary]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Campaign: {} — {} runs × {:.0} s, seed {}\n",
        info.scenario, info.runs, info.duration_s, info.seed
    );
    if let Some(k) = &info.vary_key {
        let _ = writeln!(s, "Swept: `{k}` = {}\n", info.vary_values.join(", "));
    }
    let _ = writeln!(
        s,
        "Localization and strength errors: µ ± σ over every steady-state estimate of every run. Lock: error < {} m for ≥ {:.0} % of the window. Wrong lock: a high-trust (≥ {}) estimate with error > r2. Update time: wall time per filter update (this machine), median ± σ over runs.\n",
        updraft_pipeline::summary::LOCK_RADIUS_M,
        updraft_pipeline::summary::LOCK_FRACTION * 100.0,
        info.lock_trust
    );
    s.push_str(&cells_table(info, cells));
    s
}

/// The tables of `rows` split by `info.by` (none without), each with its heading.
pub fn binned_md(info: &CampaignInfo, rows: &[crate::io::RunRow]) -> String {
    let mut s = String::new();
    let Some(by) = &info.by else { return s };
    let _ = writeln!(s, "\n## Split by `{by}`");
    for b in crate::aggregate::bins(by, rows) {
        let _ = writeln!(s, "\n### {} ({} flights)\n", b.label, b.flights);
        if b.rows.is_empty() {
            let _ = writeln!(s, "No flight.");
        } else {
            s.push_str(&cells_table(info, &crate::aggregate::aggregate(&b.rows)));
        }
    }
    s
}

/// The soaring loop's table (runs that flew `guidance.mode = "soar"`; empty
/// without): per cell, the share of runs that found and climbed a thermal, the
/// encounters (lift triggers) per run and the share of them that reached a locked
/// estimate, the median time to the first climb, thermals climbed per hour, the
/// localization error while centring (mean of the runs' means and of their p95), the
/// time centring, the height gained while centring and over the flight, the climb rate
/// while centring (total gain over total time), the motor energy and the wrong-lock
/// rate while centring (mean over the runs that centred).
pub fn soaring_md(info: &CampaignInfo, rows: &[crate::io::RunRow]) -> String {
    let mut s = String::new();
    let soar: Vec<&crate::io::RunRow> = rows.iter().filter(|r| r.has_soar()).collect();
    if soar.is_empty() {
        return s;
    }
    let vary = info.vary_key.is_some();
    let mut keys: Vec<(String, crate::spec::Estimator)> = Vec::new();
    for r in &soar {
        let k = (r.vary_value.clone(), r.spec());
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    let _ = writeln!(
        s,
        "\n## Soaring loop\n\nFound and climbed: a centring that gained ≥ {} m. Locked encounter: an estimate of trust ≥ {} within {} m of the true centre during it. Error while centring: over the estimates made while centring (mean of the runs' means / of their p95). Climb rate: height gained while centring over the time centring, all runs pooled. Wrong lock: estimates while centring farther off than the true r2.\n",
        updraft_pipeline::summary::CLIMB_MIN_M,
        info.lock_trust,
        updraft_pipeline::summary::LOCK_RADIUS_M
    );
    let _ = writeln!(
        s,
        "| {}estimator | particles | runs | found and climbed | encounters per run | locked encounters | time to first climb (s) | thermals per hour | error while centring mean / p95 (m) | time centring (s) | gain centring (m) | altitude gain (m) | climb rate centring (m/s) | motor energy (kJ) | wrong-lock rate |",
        if vary { "value | " } else { "" }
    );
    let _ = writeln!(
        s,
        "|{}---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        if vary { "---|" } else { "" }
    );
    let mean = |v: Vec<f64>| {
        let (m, _, _) = updraft_interfaces::stats::mean_std(&v);
        m
    };
    for (value, spec) in keys {
        let rs: Vec<&&crate::io::RunRow> = soar
            .iter()
            .filter(|r| r.vary_value == value && r.spec() == spec)
            .collect();
        let n = rs.len();
        let climbed = rs.iter().filter(|r| r.soar_climbed == Some(1)).count();
        let enc: u64 = rs.iter().filter_map(|r| r.soar_encounters).sum();
        let locked: u64 = rs.iter().filter_map(|r| r.soar_encounters_locked).sum();
        let first: Vec<f64> = rs
            .iter()
            .filter_map(|r| r.soar_time_to_first_climb_s)
            .collect();
        let t_c: f64 = rs.iter().filter_map(|r| r.soar_centring_time_s).sum();
        let g_c: f64 = rs.iter().filter_map(|r| r.soar_centring_gain_m).sum();
        let _ = writeln!(
            s,
            "| {}{} | {} | {} | {:.0} % | {:.2} | {} | {} | {} | {} / {} | {} | {} | {} | {} | {} | {} |",
            if vary {
                format!("{value} | ")
            } else {
                String::new()
            },
            spec.kind(),
            spec.particles()
                .map_or_else(|| "–".into(), |p| p.to_string()),
            n,
            100.0 * climbed as f64 / n.max(1) as f64,
            enc as f64 / n.max(1) as f64,
            if enc > 0 {
                format!("{:.0} %", 100.0 * locked as f64 / enc as f64)
            } else {
                "–".into()
            },
            fmt_o(updraft_interfaces::stats::median(&first), 0),
            fmt_o(
                mean(rs.iter().filter_map(|r| r.soar_thermals_per_hour).collect()),
                2
            ),
            fmt_o(
                mean(
                    rs.iter()
                        .filter_map(|r| r.soar_centring_err_mean_m)
                        .collect()
                ),
                1
            ),
            fmt_o(
                mean(
                    rs.iter()
                        .filter_map(|r| r.soar_centring_err_p95_m)
                        .collect()
                ),
                1
            ),
            fmt_o(Some(t_c / n.max(1) as f64), 0),
            fmt_o(Some(g_c / n.max(1) as f64), 0),
            fmt_o(
                mean(rs.iter().filter_map(|r| r.soar_altitude_gain_m).collect()),
                0
            ),
            fmt_o((t_c > 0.0).then(|| g_c / t_c), 2),
            fmt_o(
                mean(rs.iter().filter_map(|r| r.soar_motor_energy_j).collect()).map(|j| j / 1000.0),
                1
            ),
            mean(rs.iter().filter_map(|r| r.soar_wrong_lock_rate).collect())
                .map(|w| format!("{:.1} %", 100.0 * w))
                .unwrap_or_else(|| "–".into()),
        );
    }
    s
}

/// The header and one line per cell.
fn cells_table(info: &CampaignInfo, cells: &[CellSummary]) -> String {
    let mut s = String::new();
    let vary = info.vary_key.is_some();
    let _ = writeln!(
        s,
        "| {}estimator | particles | localization error (m) | strength error (W) | strength error (m/s) | update time (µs) | lock rate | time to lock (s) | wrong-lock rate | error trust ≥ {} / < {} (m) | verdict |",
        if vary { "value | " } else { "" },
        info.lock_trust,
        info.lock_trust
    );
    let _ = writeln!(
        s,
        "|{}---|---|---|---|---|---|---|---|---|---|---|",
        if vary { "---|" } else { "" }
    );
    for c in cells {
        let _ = writeln!(
            s,
            "| {}{} | {} | {} | {} | {} | {} | {:.0} % | {} | {} | {} / {} | {} |",
            if vary {
                format!("{} | ", c.vary_value)
            } else {
                String::new()
            },
            c.estimator.kind(),
            c.estimator
                .particles()
                .map_or_else(|| "–".into(), |n| n.to_string()),
            fmt_pm(c.loc_err_mean_m, c.loc_err_std_m, 1),
            fmt_pm(c.strength_err_mean_w, c.strength_err_std_w, 1),
            fmt_pm(c.strength_err_mean_mps, c.strength_err_std_mps, 2),
            fmt_pm(c.update_us_median, c.update_us_std, 1),
            100.0 * c.lock_rate,
            fmt_o(c.time_to_lock_median_s, 0),
            c.wrong_lock_rate
                .map(|w| format!("{:.1} %", 100.0 * w))
                .unwrap_or_else(|| "–".into()),
            fmt_o(c.high_trust_err_m, 1),
            fmt_o(c.low_trust_err_m, 1),
            c.verdict
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::aggregate::aggregate;
    use crate::io::tests::row;
    use crate::spec::{Estimator, EstimatorKind};

    #[test]
    fn one_line_per_cell_with_its_figures() {
        let info = CampaignInfo {
            scenario: "paper-default".into(),
            seed: 7,
            runs: 2,
            duration_s: 120.0,
            vary_key: Some("filter.update_hz".into()),
            vary_values: vec!["1".into()],
            estimators: vec![Estimator::new(EstimatorKind::Rapf, 600)],
            lock_trust: 0.8,
            shard: None,
            version: "0".into(),
            by: None,
        };
        let mut rows = vec![
            row(0, EstimatorKind::Rapf, Some(5.0)),
            row(1, EstimatorKind::Rapf, Some(7.0)),
            row(0, EstimatorKind::Ekf, None),
        ];
        for r in &mut rows {
            r.vary_value = "1".into();
        }
        rows[1].update_us_median = Some(31.5);
        rows[1].wrong_locks = 2;
        rows[2].wrong_locks = 0;
        let t = table_md(&info, &aggregate(&rows));
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(
            lines[0],
            "# Campaign: paper-default — 2 runs × 120 s, seed 7"
        );
        assert_eq!(lines[2], "Swept: `filter.update_hz` = 1");
        assert_eq!(
            lines[8],
            "| 1 | rapf | 600 | 6.0 ± 2.2 | 0.3 ± 0.1 | 0.01 ± 0.00 | 21.5 ± 5.0 | 100 % | 33 | 1.9 % | 4.0 / 40.0 | good |"
        );
        assert_eq!(
            lines[9],
            "| 1 | ekf | – | – | 0.3 ± 0.1 | 0.01 ± 0.00 | 21.5 | 0 % | – | 0.0 % | 4.0 / 40.0 | wrong |"
        );
        assert_eq!(lines.len(), 10);
    }
}
