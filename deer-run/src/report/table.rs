//! The paper's table layout (rows methods, columns settings, mean ± variance of the
//! normalized score, the best of each column in bold) as Markdown, and every group's
//! numbers as CSV, one row each.

use super::stats::mean_and_spread;
use super::{Group, Report};

/// A group's cell text and the number it is ranked by: the normalized score's mean ±
/// variance when the reference returns are known (the paper's tables), else the final
/// return's mean ± std.
fn cell(report: &Report, group: &Group) -> (String, f64) {
    let returns = group.returns();
    match report.normalization {
        Some(n) => {
            let (mean, _, var) = mean_and_spread(&n.scores(&returns));
            (format!("{mean:.3} ± {var:.4}"), mean)
        }
        None => {
            let (mean, std, _) = mean_and_spread(&returns);
            (format!("{mean:.1} ± {std:.1}"), mean)
        }
    }
}

/// The table in Markdown, with a line saying what its numbers are.
pub(super) fn markdown(report: &Report) -> String {
    let mut out = String::new();
    out.push_str(&format!("| {} |", escape(&report.row_axis)));
    for column in &report.columns {
        out.push_str(&format!(" {} |", escape(column)));
    }
    out.push_str("\n|---|");
    for _ in &report.columns {
        out.push_str("---|");
    }
    out.push('\n');
    let best: Vec<Option<f64>> = report
        .columns
        .iter()
        .map(|c| {
            report
                .rows
                .iter()
                .filter_map(|r| report.group(r, c).map(|g| cell(report, g).1))
                .filter(|v| v.is_finite())
                .max_by(f64::total_cmp)
        })
        .collect();
    for row in &report.rows {
        out.push_str(&format!("| {} |", escape(row)));
        for (column, best) in report.columns.iter().zip(&best) {
            match report.group(row, column) {
                Some(g) => {
                    let (text, value) = cell(report, g);
                    let seeds = g.runs.len();
                    if Some(value) == *best {
                        out.push_str(&format!(" **{text}** ({seeds}) |"));
                    } else {
                        out.push_str(&format!(" {text} ({seeds}) |"));
                    }
                }
                None => out.push_str(" – |"),
            }
        }
        out.push('\n');
    }
    out.push('\n');
    out.push_str(&match report.normalization {
        Some(n) => format!(
            "Normalized score (R − {r}) / ({e} − {r}) of the {what} R, mean ± \
             variance over seeds (their number in parentheses); the best of each column in bold.\n",
            r = n.random,
            e = n.expert,
            what = report.at.evaluation()
        ),
        None => format!(
            "The {what}, mean ± std over seeds (their number in parentheses); the best of each \
             column in bold.\n",
            what = report.at.evaluation()
        ),
    });
    out
}

/// `|` inside a Markdown cell.
fn escape(text: &str) -> String {
    text.replace('|', "\\|")
}

/// Every group as one CSV row: its name, row and column, the seeds, the final returns'
/// mean and std, the normalized score's mean and variance (empty without reference
/// returns), and each seed's return (`;`-separated).
pub(super) fn csv(report: &Report) -> String {
    let mut out = String::from(
        "group,row,column,seeds,return_mean,return_std,score_mean,score_var,returns\n",
    );
    for g in &report.groups {
        let returns = g.returns();
        let (mean, std, _) = mean_and_spread(&returns);
        let (score_mean, score_var) =
            report
                .normalization
                .map_or((String::new(), String::new()), |n| {
                    let (m, _, v) = mean_and_spread(&n.scores(&returns));
                    (format!("{m}"), format!("{v}"))
                });
        let each: Vec<String> = returns.iter().map(|r| format!("{r}")).collect();
        out.push_str(&format!(
            "{},{},{},{},{mean},{std},{score_mean},{score_var},{}\n",
            field(&g.name),
            field(&g.row),
            field(&g.column),
            g.runs.len(),
            each.join(";")
        ));
    }
    out
}

/// A CSV field, quoted when it holds a comma, a quote or a line break.
fn field(text: &str) -> String {
    if text.contains([',', '"', '\n']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}
