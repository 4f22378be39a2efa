//! `deer report` and `deer sweep`'s report: runs grouped over seeds, with their final eval
//! returns and the paper's normalized score, `(R - R_random) / (R_expert - R_random)`, as
//! a text table, the paper's table layout in Markdown and CSV (`table.rs`), and learning
//! curves and return-vs-value plots in PNG and SVG (`plot.rs`).
//!
//! `--at-step N` ([`ReturnAt::Step`]) takes each run's evaluation at step `N` instead of its
//! last one, so runs of different budgets compare at one step (and a run still going counts
//! once it got there); its curves stop at `N`.
//!
//! A sweep's folder (with its `sweep.json`) lays its table out by axis: the rows are the
//! options of the row axis (`[report] rows`, default `method`), the columns the
//! combinations of the other axes' options. Loose run folders are grouped by their folder
//! names without the seed (`deer run` names a folder after its run; a folder renamed or
//! copied in keeps its own group, even if two specs gave the same run name), one row per
//! group and one column.

mod plot;
mod stats;
mod table;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::run_dir::{RunStatus, Summary, group_of};
use crate::sweep::Manifest;
use deer_core::{Error, Result};

pub use stats::Normalization;

/// A run folder and its summary.
type RunSummary = (PathBuf, Summary);

/// Which evaluation of each run a report takes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ReturnAt {
    /// The last one of a completed run.
    #[default]
    Final,
    /// The one at this env step, of any run that got there.
    Step(u64),
}

impl ReturnAt {
    /// What the tables call the return: `final return`, `return at step 50000`.
    fn label(self) -> String {
        match self {
            Self::Final => "final return".into(),
            Self::Step(step) => format!("return at step {step}"),
        }
    }

    /// The run's return, or why it has none here.
    fn of(self, summary: &Summary) -> std::result::Result<f64, String> {
        match (self, summary.final_eval_return, summary.status) {
            (Self::Final, Some(r), RunStatus::Completed) => Ok(r),
            (Self::Final, _, status) => Err(format!("{status:?}")),
            (Self::Step(step), _, _) => summary
                .evals
                .iter()
                .find(|e| e.step == step)
                .map(|e| e.mean)
                .ok_or_else(|| format!("no evaluation at step {step}")),
        }
    }

    /// What the figures and footnotes call it: `final evaluation return`, `evaluation
    /// return at step 50000`.
    fn evaluation(self) -> String {
        match self {
            Self::Final => "final evaluation return".into(),
            Self::Step(step) => format!("evaluation return at step {step}"),
        }
    }

    /// Whether an evaluation at `step` belongs to the report's curves.
    fn covers(self, step: u64) -> bool {
        match self {
            Self::Final => true,
            Self::Step(last) => step <= last,
        }
    }
}

/// One run of a group.
#[derive(Clone, Debug)]
struct RunRecord {
    /// The run's name.
    name: String,
    /// Its eval return at the report's [`ReturnAt`].
    final_return: f64,
    /// Every evaluation's (step, mean return).
    evals: Vec<(u64, f64)>,
}

/// Runs that differ only in their seed.
#[derive(Clone, Debug)]
struct Group {
    /// The run name without its seed (`pendulum__sac__const4`, `dcac__delay-4`).
    name: String,
    /// The row (the row axis's label) and column (the other labels) it goes in.
    row: String,
    column: String,
    runs: Vec<RunRecord>,
}

/// The completed runs under some paths, grouped over seeds, and what was skipped.
#[derive(Clone, Debug)]
pub struct Report {
    groups: Vec<Group>,
    skipped: Vec<String>,
    normalization: Option<Normalization>,
    /// Which evaluation of each run it takes.
    at: ReturnAt,
    /// The rows' and columns' order, and each numeric grid axis: (axis, label → value,
    /// the position of its label among a cell's labels).
    rows: Vec<String>,
    columns: Vec<String>,
    row_axis: String,
    /// The row axis's position among a sweep cell's labels.
    row_position: Option<usize>,
    numeric_axes: Vec<NumericAxis>,
}

/// A grid axis of numbers: what a return-vs-value plot draws along x.
#[derive(Clone, Debug)]
struct NumericAxis {
    name: String,
    position: usize,
    values: BTreeMap<String, f64>,
}

impl Report {
    /// Reads the runs under `paths` (each a run folder, a folder of run folders, or a
    /// sweep's folder), taking each one's return `at`; `flags` (the command line's
    /// reference returns) take the place of a sweep's own. A run whose `summary.json`
    /// cannot be read is skipped with a warning on stderr; none with a return there is an
    /// error.
    pub fn read(paths: &[PathBuf], flags: Option<Normalization>, at: ReturnAt) -> Result<Self> {
        let manifest = match paths {
            [one] => Manifest::read(one)?,
            _ => None,
        };
        let (read, unreadable) = summaries(paths)?;
        for warning in &unreadable {
            crate::output::to_stderr(&format!("warning: skipped {warning}"));
        }
        let normalization = match (flags, &manifest) {
            (Some(n), _) => Some(n),
            (None, Some(m)) => normalization(m.random_return, m.expert_return)?,
            (None, None) => None,
        };
        let layout = manifest.as_ref().map(|m| Layout::of(m, at));
        let mut groups: Vec<Group> = Vec::new();
        let mut skipped = Vec::new();
        for (dir, summary) in read {
            let folder = dir.file_name().map(|n| n.to_string_lossy().into_owned());
            let r = match at.of(&summary) {
                Ok(r) => r,
                Err(why) => {
                    skipped.push(format!("{} ({why})", dir.display()));
                    continue;
                }
            };
            let cell = layout
                .as_ref()
                .zip(folder.as_deref())
                .and_then(|(l, f)| l.place(f));
            let (name, row, column) = match cell {
                Some(placed) => placed,
                None if layout.is_some() => continue,
                None => {
                    let group =
                        group_of(folder.as_deref().unwrap_or(&summary.run_name)).to_string();
                    (group.clone(), group, at.label())
                }
            };
            let record = RunRecord {
                name: folder.clone().unwrap_or_else(|| summary.run_name.clone()),
                final_return: r,
                evals: summary
                    .evals
                    .iter()
                    .filter(|e| at.covers(e.step))
                    .map(|e| (e.step, e.mean))
                    .collect(),
            };
            match groups.iter_mut().find(|g| g.name == name) {
                Some(g) => g.runs.push(record),
                None => groups.push(Group {
                    name,
                    row,
                    column,
                    runs: vec![record],
                }),
            }
        }
        if groups.is_empty() {
            let what = match at {
                ReturnAt::Final => "no completed run".to_string(),
                ReturnAt::Step(step) => format!("no run with an evaluation at step {step}"),
            };
            return Err(Error::spec(format!(
                "{what} under {}",
                paths
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        let row_position = layout.as_ref().map(|l| l.row_position);
        let (rows, columns, row_axis, numeric_axes) = match &layout {
            Some(l) => (
                l.rows.clone(),
                l.columns.clone(),
                l.row_axis.clone(),
                l.numeric.clone(),
            ),
            None => {
                groups.sort_by(|a, b| a.name.cmp(&b.name));
                (
                    groups.iter().map(|g| g.row.clone()).collect(),
                    vec![at.label()],
                    "runs".to_string(),
                    Vec::new(),
                )
            }
        };
        Ok(Self {
            groups,
            skipped,
            normalization,
            at,
            rows,
            columns,
            row_axis,
            row_position,
            numeric_axes,
        })
    }

    /// The text table: one line per group of completed runs, with the seeds, the mean ±
    /// std of their final eval returns (each the mean true return of the run's last
    /// evaluation), the normalized score's mean ± variance (as the paper's tables) when
    /// the reference returns are known, and every seed's final return; then the runs that
    /// did not complete.
    pub fn text_lines(&self) -> Vec<String> {
        let width = self
            .groups
            .iter()
            .map(|g| g.name.len())
            .max()
            .unwrap_or(0)
            .max(48);
        let mut lines = vec![format!(
            "{:<width$} {:>5} {:>20} {:>22}  per seed",
            "runs",
            "seeds",
            self.at.label(),
            "normalized (var)"
        )];
        for group in &self.groups {
            let returns = group.returns();
            let (mean, std, _) = stats::mean_and_spread(&returns);
            let normalized = self.normalization.map_or_else(
                || "-".to_string(),
                |n| {
                    let (m, _, var) = stats::mean_and_spread(&n.scores(&returns));
                    format!("{m:.3} ± {var:.4}")
                },
            );
            let seeds: Vec<String> = group
                .runs
                .iter()
                .map(|r| {
                    format!(
                        "{}={:.1}",
                        r.name.rsplit_once("__").map_or("", |p| p.1),
                        r.final_return
                    )
                })
                .collect();
            lines.push(format!(
                "{:<width$} {:>5} {:>20} {normalized:>22}  {}",
                group.name,
                group.runs.len(),
                format!("{mean:.1} ± {std:.1}"),
                seeds.join(" ")
            ));
        }
        if let Some(n) = self.normalization {
            lines.push(format!(
                "normalized = (R - {}) / ({} - {}), the random policy's and the expert's returns",
                n.random, n.expert, n.random
            ));
        }
        for s in &self.skipped {
            lines.push(format!("not counted (did not complete): {s}"));
        }
        lines
    }

    /// Writes `report.md`, `report.csv`, the learning curves (`curves.png`, `curves.svg`)
    /// and, for each grid axis of numbers, `return-vs-{axis}.png` / `.svg` into `out`;
    /// returns the files written.
    pub fn write(&self, out: &Path) -> Result<Vec<PathBuf>> {
        std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
        let mut written = Vec::new();
        let md = out.join("report.md");
        crate::run_dir::RunDir::write_atomic(&md, table::markdown(self).as_bytes())?;
        written.push(md);
        let csv = out.join("report.csv");
        crate::run_dir::RunDir::write_atomic(&csv, table::csv(self).as_bytes())?;
        written.push(csv);
        written.extend(plot::curves(self, out)?);
        for axis in &self.numeric_axes {
            written.extend(plot::versus(self, axis, out)?);
        }
        Ok(written)
    }

    fn group(&self, row: &str, column: &str) -> Option<&Group> {
        self.groups
            .iter()
            .find(|g| g.row == row && g.column == column)
    }
}

impl Group {
    fn returns(&self) -> Vec<f64> {
        self.runs.iter().map(|r| r.final_return).collect()
    }
}

/// Where a sweep's cells go in the table.
struct Layout {
    row_axis: String,
    row_position: usize,
    rows: Vec<String>,
    columns: Vec<String>,
    numeric: Vec<NumericAxis>,
    /// Each cell folder's labels.
    cells: BTreeMap<String, Vec<String>>,
    /// The column of a sweep with one axis.
    only_column: String,
}

impl Layout {
    fn of(m: &Manifest, at: ReturnAt) -> Self {
        let only_column = at.label();
        let row_position = m
            .rows
            .as_ref()
            .or_else(|| {
                m.axes
                    .iter()
                    .find(|a| *a == crate::sweep_spec::DEFAULT_ROWS)
            })
            .and_then(|r| m.axes.iter().position(|a| a == r))
            .unwrap_or(0);
        let row_axis = m
            .axes
            .get(row_position)
            .cloned()
            .unwrap_or_else(|| "runs".into());
        let (mut rows, mut columns) = (Vec::new(), Vec::new());
        for cell in &m.cells {
            let (row, column) = split_labels(&cell.labels, row_position, &only_column);
            if !rows.contains(&row) {
                rows.push(row);
            }
            if !columns.contains(&column) {
                columns.push(column);
            }
        }
        let numeric = m
            .axes
            .iter()
            .enumerate()
            .filter(|&(i, _)| i != row_position)
            .filter_map(|(position, name)| {
                let values: BTreeMap<String, f64> = m
                    .values
                    .iter()
                    .filter(|(axis, _, _)| axis == name)
                    .map(|(_, label, v)| (label.clone(), *v))
                    .collect();
                (values.len() > 1).then(|| NumericAxis {
                    name: name.clone(),
                    position,
                    values,
                })
            })
            .collect();
        Self {
            row_axis,
            row_position,
            rows,
            columns,
            numeric,
            cells: m
                .cells
                .iter()
                .map(|c| (c.name.clone(), c.labels.clone()))
                .collect(),
            only_column,
        }
    }

    /// The group, row and column of the cell folder `folder`.
    fn place(&self, folder: &str) -> Option<(String, String, String)> {
        let labels = self.cells.get(folder)?;
        let (row, column) = split_labels(labels, self.row_position, &self.only_column);
        Some((labels.join("__"), row, column))
    }
}

/// A cell's row label (the one at `row`) and column label (the others, joined by ` / `;
/// `only_column` when there are none).
fn split_labels(labels: &[String], row: usize, only_column: &str) -> (String, String) {
    let row_label = labels
        .get(row)
        .cloned()
        .unwrap_or_else(|| labels.join("__"));
    let others: Vec<&str> = labels
        .iter()
        .enumerate()
        .filter(|&(i, _)| i != row)
        .map(|(_, l)| l.as_str())
        .collect();
    let column = if others.is_empty() {
        only_column.to_string()
    } else {
        others.join(" / ")
    };
    (row_label, column)
}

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
    fn labels_split() {
        assert_eq!(
            split_labels(&["a".into(), "b".into(), "c".into()], 1, "final return"),
            ("b".to_string(), "a / c".to_string())
        );
        assert_eq!(
            split_labels(&["a".into()], 0, "final return"),
            ("a".to_string(), "final return".to_string())
        );
    }
}
