//! Monte Carlo campaigns: every estimator evaluated on identical simulated flights —
//! the paper's Table II, the ArduSoar- and XCSoar-style baselines beside it, and
//! sensitivity sweeps over any scenario key.
//!
//! Each run `i` of a campaign (whatever the shard or thread count) flies the scenario
//! with seed `derive_seed(campaign seed, i)`. The flight is simulated once per run by
//! the in-process pipeline; then every requested estimator replays the same
//! `EnergyRate` + `NavState` stream, exactly as the pipeline feeds its filter, and is
//! scored by the one run summary ([`updraft_pipeline::summarize`]). Results are plain
//! data: one [`RunRow`] per run and estimator, aggregated into one [`CellSummary`] per
//! (swept value, estimator).
//!
//! - [`spec`]: the typed inputs — estimators, shards, sweeps — and their text forms.
//! - [`run`](mod@run): the plan ([`CampaignConfig`] → [`Plan`]) and flying it over threads.
//! - [`aggregate`](mod@aggregate): the cells of the table from the rows, and their verdicts.
//! - [`table`]: the markdown table, and one per bin of a drawn value (`--by`).
//! - [`io`]: runs.csv, summary.json and campaign.json, written and read back exactly.
//! - [`plot`]: the plots of a sweep.
//! - [`merge`] (here): shards combined into the campaign they are parts of.
//!
//! Statistics are those of [`updraft_interfaces::stats`]: medians and percentiles by
//! nearest rank (the median of an even count is the lower middle value), means and
//! population standard deviations over finite values. The one computation of its own
//! is the pooled mean and standard deviation of a cell (see [`aggregate`](mod@aggregate)).
//!
//! Nothing here prints; progress is reported through a callback.

pub mod aggregate;
pub mod io;
pub mod plot;
pub mod run;
pub mod spec;
pub mod table;

pub use aggregate::{CellSummary, aggregate};
pub use io::{CampaignInfo, RunRow};
pub use run::{CampaignConfig, DEFAULT_ESTIMATORS, DEFAULT_PARTICLES, DEFAULT_RUNS, Plan, run};
pub use spec::{By, Estimator, EstimatorKind, FILTER_PARTICLES, MAX_PARTICLES, Shard, Vary};

use std::fmt;
use std::path::PathBuf;

/// What went wrong, naming the bad input.
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// A setting of the campaign is out of range or inconsistent.
    Config(String),
    /// A flight could not be simulated.
    Flight { run: usize, message: String },
    /// A file could not be written, read or understood.
    File { path: PathBuf, message: String },
    /// Shards that are not parts of one campaign.
    Merge(String),
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Config(m) | Self::Merge(m) => f.write_str(m),
            Self::Flight { run, message } => write!(f, "run {run}: {message}"),
            Self::File { path, message } => write!(f, "{}: {message}", path.display()),
        }
    }
}

impl std::error::Error for Error {}

/// A campaign's settings and results: what its output directory holds.
#[derive(Debug, Clone, PartialEq)]
pub struct Campaign {
    /// Its settings (campaign.json).
    pub info: CampaignInfo,
    /// One row per run and estimator, by swept value, then run, then estimator (runs.csv).
    pub rows: Vec<RunRow>,
}

impl Campaign {
    /// The table's cells (summary.json).
    pub fn cells(&self) -> Vec<CellSummary> {
        aggregate(&self.rows)
    }

    /// The markdown table (table.md), then one per bin of `info.by` if set.
    pub fn table(&self) -> String {
        self.table_of(&self.cells())
    }

    /// [`table`](Self::table) from cells already aggregated ([`cells`](Self::cells)).
    pub fn table_of(&self, cells: &[CellSummary]) -> String {
        table::table_md(&self.info, cells)
            + &table::soaring_md(&self.info, &self.rows)
            + &table::binned_md(&self.info, &self.rows)
    }
}

/// Combines the shards of one campaign (each with where it came from, for errors)
/// into the campaign an unsharded run would have produced: rows in the same order,
/// settings without a shard. Fails if the settings differ, a run appears twice or a
/// row names an estimator or value the settings do not have.
pub fn merge(parts: impl IntoIterator<Item = (PathBuf, Campaign)>) -> Result<Campaign, Error> {
    let mut first: Option<(PathBuf, CampaignInfo)> = None;
    let mut rows = Vec::new();
    let mut shards = Vec::new();
    for (origin, part) in parts {
        let mut info = part.info;
        shards.extend(info.shard.take());
        match &first {
            None => first = Some((origin.clone(), info)),
            Some((first_origin, first_info)) if *first_info != info => {
                return Err(Error::Merge(format!(
                    "{}: a different campaign (settings in campaign.json differ from {})",
                    origin.display(),
                    first_origin.display()
                )));
            }
            Some(_) => {}
        }
        let info = &first.as_ref().expect("set above").1;
        for (i, row) in part.rows.into_iter().enumerate() {
            let key = info.row_order(&row).ok_or_else(|| {
                Error::Merge(format!(
                    "{}: row {} ({} run {}, value {:?}) is not of this campaign",
                    origin.display(),
                    i + 1,
                    row.spec(),
                    row.run,
                    row.vary_value
                ))
            })?;
            rows.push((key, row));
        }
    }
    let (_, info) = first.ok_or_else(|| Error::Merge("no shard to merge".into()))?;
    rows.sort_by_key(|(key, _)| *key);
    // Saturating: a damaged campaign.json may declare any count.
    let expected = info
        .runs
        .saturating_mul(info.estimators.len())
        .saturating_mul(info.vary_values.len().max(1));
    for w in rows.windows(2) {
        if w[0].0 == w[1].0 {
            let r = &w[0].1;
            return Err(Error::Merge(format!(
                "run {} of {} appears in two shards",
                r.run,
                r.spec()
            )));
        }
    }
    if rows.len() != expected {
        let mut given: Vec<String> = shards.iter().map(|s| s.to_string()).collect();
        given.sort();
        // The first few missing shards by name, then how many more (N may be huge).
        const LISTED: usize = 8;
        let missing = match shards.first().map(|s| s.n()) {
            Some(n) if shards.iter().all(|s| s.n() == n) => {
                let given: std::collections::BTreeSet<usize> =
                    shards.iter().map(|s| s.k()).collect();
                let count = n - given.len();
                let mut listed: Vec<String> = (1..=n)
                    .filter(|k| !given.contains(k))
                    .take(LISTED)
                    .map(|k| format!("{k}/{n}"))
                    .collect();
                if count > LISTED {
                    listed.push(format!("and {} more", count - LISTED));
                }
                listed.join(", ")
            }
            _ => String::new(),
        };
        return Err(Error::Merge(format!(
            "incomplete: {} of the campaign's {expected} flights (shards given: {}{})",
            rows.len(),
            if given.is_empty() {
                "none".to_string()
            } else {
                given.join(", ")
            },
            if missing.is_empty() {
                String::new()
            } else {
                format!("; missing: {missing}")
            }
        )));
    }
    Ok(Campaign {
        info,
        rows: rows.into_iter().map(|(_, r)| r).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::tests::row;

    fn info() -> CampaignInfo {
        CampaignInfo {
            scenario: "s".into(),
            seed: 1,
            runs: 3,
            duration_s: 60.0,
            vary_key: None,
            vary_values: vec![],
            estimators: vec![
                Estimator::new(EstimatorKind::Rapf, 600),
                Estimator::new(EstimatorKind::Ekf, 0),
            ],
            lock_trust: 0.8,
            shard: None,
            version: "0".into(),
            by: None,
        }
    }

    fn part(shard: (usize, usize), runs: &[usize]) -> (PathBuf, Campaign) {
        let mut info = info();
        info.shard = Some(Shard::new(shard.0, shard.1).unwrap());
        let rows = runs
            .iter()
            .flat_map(|&r| {
                [
                    row(r, EstimatorKind::Ekf, None),
                    row(r, EstimatorKind::Rapf, Some(5.0)),
                ]
            })
            .collect();
        (format!("shard{}", shard.0).into(), Campaign { info, rows })
    }

    #[test]
    fn shards_merge_in_the_unsharded_order() {
        let merged = merge([part((2, 2), &[1]), part((1, 2), &[0, 2])]).unwrap();
        assert_eq!(merged.info, info());
        let order: Vec<(usize, EstimatorKind)> =
            merged.rows.iter().map(|r| (r.run, r.estimator)).collect();
        use EstimatorKind::{Ekf, Rapf};
        assert_eq!(
            order,
            [
                (0, Rapf),
                (0, Ekf),
                (1, Rapf),
                (1, Ekf),
                (2, Rapf),
                (2, Ekf)
            ]
        );
    }

    #[test]
    fn merge_refuses_duplicates_strangers_and_other_campaigns() {
        let err = merge([part((1, 2), &[0]), part((2, 2), &[0])]).unwrap_err();
        assert_eq!(err.to_string(), "run 0 of rapf 600 appears in two shards");

        let (origin, mut c) = part((1, 1), &[0]);
        c.rows[1].particles = 300;
        let err = merge([(origin, c)]).unwrap_err().to_string();
        assert!(err.contains("shard1: row 2 (rapf 300 run 0"), "{err}");

        let (origin, mut c) = part((2, 2), &[1]);
        c.info.seed = 2;
        let err = merge([part((1, 2), &[0]), (origin, c)])
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("shard2: a different campaign"), "{err}");
    }
}
