//! `deer report` and `deer sweep`: runs grouped over seeds, with their final eval returns
//! and the paper's normalized score, `(R - R_random) / (R_expert - R_random)`.

use std::collections::BTreeMap;
use std::path::PathBuf;

use crate::run_dir::{RunStatus, Summary};
use crate::trainer::{self, TrainOptions};
use crate::{Error, Result, RunSpec};

/// The two reference returns of the normalized score.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Normalization {
    /// The random policy's return (score 0).
    pub random: f64,
    /// The expert's return (score 1).
    pub expert: f64,
}

impl Normalization {
    fn score(&self, r: f64) -> f64 {
        (r - self.random) / (self.expert - self.random)
    }
}

/// A run folder and its summary.
type RunSummary = (PathBuf, Summary);

/// The summaries under `paths` (each a run folder, or a folder of run folders), and the
/// folders whose `summary.json` could not be read, with why: one unreadable run does not
/// hide the others.
fn summaries(paths: &[PathBuf]) -> Result<(Vec<RunSummary>, Vec<String>)> {
    let mut folders = Vec::new();
    for path in paths {
        if path.join("summary.json").is_file() {
            folders.push(path.clone());
        } else {
            let entries = std::fs::read_dir(path).map_err(|e| Error::io(path, e))?;
            let mut found: Vec<PathBuf> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.join("summary.json").is_file())
                .collect();
            found.sort();
            folders.extend(found);
        }
    }
    let (mut read, mut unreadable) = (Vec::new(), Vec::new());
    for dir in folders {
        let path = dir.join("summary.json");
        let summary = std::fs::read_to_string(&path)
            .map_err(|e| e.to_string())
            .and_then(|text| serde_json::from_str::<Summary>(&text).map_err(|e| e.to_string()));
        match summary {
            Ok(summary) => read.push((dir, summary)),
            Err(e) => unreadable.push(format!("{}: not a run summary: {e}", path.display())),
        }
    }
    Ok((read, unreadable))
}

/// A run name without its seed, `pendulum__sac__const4` for `pendulum__sac__const4__s2`
/// (or `..._s2-1`, the folder name of a second run of the same name).
fn group_of(run_name: &str) -> &str {
    let Some((group, seed)) = run_name.rsplit_once("__s") else {
        return run_name;
    };
    let digits = |s: &str| !s.is_empty() && s.chars().all(|c| c.is_ascii_digit());
    let seed_ok = match seed.split_once('-') {
        Some((seed, copy)) => digits(seed) && digits(copy),
        None => digits(seed),
    };
    if seed_ok { group } else { run_name }
}

fn mean_and_spread(values: &[f64]) -> (f64, f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt(), var)
}

/// Prints one line per group of completed runs under `paths`: the seeds, the mean ± std of
/// their final eval returns (each the mean true return of the run's last evaluation), the
/// normalized score's mean ± variance (as the paper's tables) when `normalization` is given,
/// and every seed's final return. Runs that did not complete are listed apart; a run whose
/// `summary.json` cannot be read is skipped with a warning on stderr.
pub fn report(paths: &[PathBuf], normalization: Option<Normalization>) -> Result<()> {
    let mut groups: BTreeMap<String, Vec<(String, f64)>> = BTreeMap::new();
    let mut skipped = Vec::new();
    let (read, unreadable) = summaries(paths)?;
    for warning in &unreadable {
        crate::commands::output::to_stderr(&format!("warning: skipped {warning}"));
    }
    for (dir, summary) in read {
        match (summary.status, summary.final_eval_return) {
            (RunStatus::Completed, Some(r)) => groups
                .entry(group_of(&summary.run_name).to_string())
                .or_default()
                .push((summary.run_name.clone(), r)),
            (status, _) => skipped.push(format!("{} ({status:?})", dir.display())),
        }
    }
    if groups.is_empty() {
        return Err(Error::spec(format!(
            "no completed run under {}",
            paths
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    let mut lines = vec![format!(
        "{:<48} {:>5} {:>20} {:>22}  per seed",
        "runs", "seeds", "final return", "normalized (var)"
    )];
    for (group, runs) in &groups {
        let returns: Vec<f64> = runs.iter().map(|(_, r)| *r).collect();
        let (mean, std, _) = mean_and_spread(&returns);
        let normalized = normalization.map_or_else(
            || "-".to_string(),
            |n| {
                let scores: Vec<f64> = returns.iter().map(|&r| n.score(r)).collect();
                let (m, _, var) = mean_and_spread(&scores);
                format!("{m:.3} ± {var:.4}")
            },
        );
        let seeds: Vec<String> = runs
            .iter()
            .map(|(name, r)| format!("{}={r:.1}", name.rsplit_once("__").map_or("", |p| p.1)))
            .collect();
        lines.push(format!(
            "{group:<48} {:>5} {:>20} {normalized:>22}  {}",
            runs.len(),
            format!("{mean:.1} ± {std:.1}"),
            seeds.join(" ")
        ));
    }
    if let Some(n) = normalization {
        lines.push(format!(
            "normalized = (R - {}) / ({} - {}), the random policy's and the expert's returns",
            n.random, n.expert, n.random
        ));
    }
    for s in skipped {
        lines.push(format!("not counted (did not complete): {s}"));
    }
    crate::cli::print_lines(lines)
}

/// Trains every spec of `specs` once per seed of `seeds` (the spec's `seed` replaced),
/// one after the other, into `options.runs_dir`, then [`report`]s the runs.
pub fn sweep(
    specs: &[PathBuf],
    seeds: &[u64],
    options: &TrainOptions,
    normalization: Option<Normalization>,
) -> Result<()> {
    let mut specs_read = Vec::with_capacity(specs.len());
    for path in specs {
        specs_read.push((path, RunSpec::from_file(path)?));
    }
    let mut runs = Vec::new();
    for (path, spec) in &mut specs_read {
        for &seed in seeds {
            spec.seed = seed;
            crate::cli::print_lines([format!("sweep: {} with seed {seed}", path.display())])?;
            let outcome = trainer::train(spec, options)
                .map_err(|e| e.with_origin(&path.display().to_string()))?;
            if outcome.summary.status == RunStatus::Interrupted {
                return Err(Error::Other(format!(
                    "the sweep was stopped during {}; the finished runs are in {}",
                    outcome.run_dir.display(),
                    options.runs_dir.display()
                )));
            }
            runs.push(outcome.run_dir);
        }
    }
    report(&runs, normalization)
}

/// The normalization the `--random-return` and `--expert-return` flags give (both or none).
pub fn normalization(random: Option<f64>, expert: Option<f64>) -> Result<Option<Normalization>> {
    match (random, expert) {
        (Some(random), Some(expert)) if (expert - random).abs() > 0.0 => {
            Ok(Some(Normalization { random, expert }))
        }
        (None, None) => Ok(None),
        _ => Err(Error::spec(
            "give both --random-return and --expert-return (and make them differ), or neither",
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_group_and_scores_normalize() {
        assert_eq!(
            group_of("pendulum__sac__const4__s12"),
            "pendulum__sac__const4"
        );
        assert_eq!(
            group_of("pendulum__sac__const4__s1-2"),
            "pendulum__sac__const4"
        );
        assert_eq!(group_of("odd__name"), "odd__name");
        assert_eq!(group_of("odd__sx"), "odd__sx");
        let n = Normalization {
            random: -1200.0,
            expert: -150.0,
        };
        assert!((n.score(-150.0) - 1.0).abs() < 1e-12);
        assert!((n.score(-675.0) - 0.5).abs() < 1e-12);
        let (mean, std, var) = mean_and_spread(&[1.0, 3.0]);
        assert_eq!((mean, std, var), (2.0, 1.0, 1.0));
    }
}
