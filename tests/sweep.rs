//! `deer sweep` over a sweep file as a user runs it: `deer check` expands it, `--jobs 2`
//! gives a sequential run's numbers, a second run resumes (completed cells skipped, broken
//! ones restarted or retried, one that another process holds left alone, nothing deleted),
//! `deer report` writes the paper's table and figures, every run writes TensorBoard events,
//! and `--executor ray` (a local Ray head on loopback) gives the same results again.

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

mod common;

use std::path::Path;

use common::{deer, metrics_without_timings, stderr, stdout};

/// The base run: SACAS with tiny networks and a few hundred steps, so that the numbers
/// depend on every update.
const RUN: &str = r#"
[env]
type = "pendulum"
[delay]
type = "constant"
delay = 1
[encoder]
type = "augmented"
[agent]
type = "sac"
hidden = [16, 16]
batch_size = 16
learning_starts = 60
[train]
total_steps = 400
warmup_steps = 60
[eval]
every = 200
episodes = 1
"#;

/// Four cells: the base with two delays × two seeds.
const SWEEP: &str = r#"
kind = "sweep"
name = "grid"
base = "run.toml"
seeds = [1, 2]

[axes.method.sacas]

[grid]
"delay.delay" = [1, 3]

[report]
random_return = -1200.0
expert_return = -150.0
"#;

/// Writes the sweep file into `dir`.
fn write_sweep(dir: &Path) {
    std::fs::write(dir.join("run.toml"), RUN).unwrap();
    std::fs::write(dir.join("sweep.toml"), SWEEP).unwrap();
}

/// What must be equal between two runs of the same cell: the summary's evaluations and
/// every metric but the wall-clock ones.
fn numbers(run: &Path) -> (String, Vec<String>) {
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "completed", "{}", run.display());
    (summary["evals"].to_string(), metrics_without_timings(run))
}

const CELLS: [&str; 4] = [
    "sacas__delay-1__s1",
    "sacas__delay-1__s2",
    "sacas__delay-3__s1",
    "sacas__delay-3__s2",
];

#[test]
fn a_sweep_file_is_checked_run_in_parallel_resumed_and_reported() {
    let dir = tempfile::tempdir().unwrap();
    write_sweep(dir.path());
    let out = deer(&["check", "sweep.toml"], dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stdout(&out).contains("sweep `grid`: 4 cells = method (1) × delay.delay (2) × 2 seeds"),
        "{}",
        stdout(&out)
    );

    let sweep = |runs: &str, extra: &[&str]| {
        let mut args = vec!["sweep", "sweep.toml", "--quiet", "--runs-dir", runs];
        args.extend_from_slice(extra);
        deer(&args, dir.path())
    };
    let out = sweep("one", &["--jobs", "1", "--threads", "1"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = sweep("two", &["--jobs", "2", "--threads", "1"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = stdout(&out);
    assert!(
        text.contains("4 to run (2 at a time, 1 thread each"),
        "{text}"
    );
    for cell in CELLS {
        let (one, two) = (
            dir.path().join("one/grid").join(cell),
            dir.path().join("two/grid").join(cell),
        );
        assert_eq!(
            numbers(&one),
            numbers(&two),
            "{cell}: --jobs 2 changed the numbers"
        );
        assert!(one.join("events.out.tfevents.deer").is_file());
    }
    // The report: the text table, the paper's table, the CSV and the figures.
    let line = text
        .lines()
        .find(|l| l.starts_with("sacas__delay-3 "))
        .unwrap_or_else(|| panic!("{text}"));
    assert!(
        line.contains(" 2 ") && line.contains("s1=") && line.contains("s2="),
        "{line}"
    );
    let folder = dir.path().join("two/grid");
    let md = std::fs::read_to_string(folder.join("report.md")).unwrap();
    assert!(md.starts_with("| method | delay-1 | delay-3 |"), "{md}");
    assert_eq!(
        md.matches("**").count(),
        4,
        "the best of each column in bold: {md}"
    );
    let csv = std::fs::read_to_string(folder.join("report.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    assert!(
        csv.starts_with("group,row,column,seeds,return_mean"),
        "{csv}"
    );
    for (figure, text) in [
        ("curves", "delay-1"),
        ("return-vs-delay-delay", "delay.delay"),
    ] {
        let png = std::fs::read(folder.join(format!("{figure}.png"))).unwrap();
        assert!(
            png.starts_with(b"\x89PNG\r\n\x1a\n") && png.len() > 5_000,
            "{figure}.png"
        );
        let svg = std::fs::read_to_string(folder.join(format!("{figure}.svg"))).unwrap();
        assert!(
            svg.contains("<svg") && svg.contains(&format!(">\n{text}\n</text>")),
            "{figure}.svg has no `{text}` text"
        );
    }

    // Again: every cell completed, nothing runs.
    let out = sweep("two", &["--jobs", "2"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stdout(&out).contains("0 to run"), "{}", stdout(&out));
    // A cell killed before its first checkpoint is moved aside and run again; a failed
    // one is left alone until --retry-failed.
    let killed = folder.join("sacas__delay-1__s1");
    let failed = folder.join("sacas__delay-3__s2");
    std::fs::remove_dir_all(killed.join("checkpoint")).unwrap();
    std::fs::remove_file(killed.join("summary.json")).unwrap();
    let summary = std::fs::read_to_string(failed.join("summary.json")).unwrap();
    std::fs::write(
        failed.join("summary.json"),
        summary.replace("\"completed\"", "\"failed\""),
    )
    .unwrap();
    let out = sweep("two", &["--jobs", "2", "--threads", "1"]);
    assert!(!out.status.success(), "a failed cell fails the sweep");
    let text = stdout(&out);
    assert!(text.contains("1 to run"), "{text}");
    assert!(text.contains("sacas__delay-3__s2: failed before"), "{text}");
    assert!(stderr(&out).contains("--retry-failed"), "{}", stderr(&out));
    assert!(
        folder
            .join("sacas__delay-1__s1.old-1/metrics.csv")
            .is_file()
    );
    assert_eq!(
        numbers(&killed),
        numbers(&dir.path().join("one/grid/sacas__delay-1__s1"))
    );
    let out = sweep("two", &["--retry-failed", "--threads", "1"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(folder.join("sacas__delay-3__s2.old-1").is_dir());
    assert_eq!(
        numbers(&failed),
        numbers(&dir.path().join("one/grid/sacas__delay-3__s2"))
    );

    // A cell that another deer process holds (a second sweep over the folder, say) is left
    // as it is, though it looks killed before its first checkpoint: not moved, not started.
    let live = folder.join("sacas__delay-3__s1");
    std::fs::remove_dir_all(live.join("checkpoint")).unwrap();
    std::fs::remove_file(live.join("summary.json")).unwrap();
    let lock = std::fs::File::options()
        .write(true)
        .open(live.join("run.lock"))
        .unwrap();
    lock.lock().unwrap();
    let out = sweep("two", &["--threads", "1"]);
    assert!(
        !out.status.success(),
        "a cell it could not run fails the sweep"
    );
    let text = stdout(&out);
    assert!(text.contains("0 to run"), "{text}");
    assert!(
        text.contains("sacas__delay-3__s1: running in another deer process"),
        "{text}"
    );
    assert!(live.join("metrics.csv").is_file());
    assert!(!folder.join("sacas__delay-3__s1.old-1").exists());
    drop(lock);
}

#[test]
fn bad_sweeps_are_refused_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    write_sweep(dir.path());
    std::fs::write(
        dir.path().join("sweep.toml"),
        SWEEP.replace("\"delay.delay\"", "\"delay.dleay\""),
    )
    .unwrap();
    for args in [&["check", "sweep.toml"][..], &["sweep", "sweep.toml"]] {
        let out = deer(args, dir.path());
        assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
        let err = stderr(&out);
        assert!(
            err.contains("sweep.toml, cell sacas__dleay-1__s1 (method: sacas"),
            "{err}"
        );
        assert!(err.contains("dleay"), "{err}");
    }
    assert!(!dir.path().join("runs").exists(), "nothing was written");
}

/// The event files read back by TensorBoard's own reader (the `tensorboard` extra).
#[test]
fn tensorboard_reads_every_scalar_of_a_run() {
    let python = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    if !has_module(&python, "tensorboard") {
        return skip("tensorboard", "the TensorBoard reader test");
    }
    let dir = tempfile::tempdir().unwrap();
    write_sweep(dir.path());
    let out = deer(
        &["run", "run.toml", "--quiet", "--run-folder", "runs/one"],
        dir.path(),
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let script = r#"
import csv, sys
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
acc = EventAccumulator(sys.argv[1], size_guidance={"scalars": 0})
acc.Reload()
tags = acc.Tags()["scalars"]
rows = list(csv.DictReader(open(sys.argv[1] + "/metrics.csv")))
for tag in sorted({r["metric"] for r in rows}):
    want = [(int(r["step"]), float(r["value"])) for r in rows if r["metric"] == tag]
    got = [(e.step, e.value) for e in acc.Scalars(tag)]
    assert len(got) == len(want), (tag, len(got), len(want))
    for (s1, v1), (s2, v2) in zip(got, want):
        assert s1 == s2 and abs(v1 - v2) <= 1e-6 * max(1.0, abs(v2)), (tag, s1, v1, s2, v2)
print(len(tags), "tags", sum(len(acc.Scalars(t)) for t in tags), "scalars")
"#;
    let out = std::process::Command::new(&python)
        .args(["-c", script, "runs/one"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let text = stdout(&out);
    assert!(text.contains(" tags ") && !text.starts_with("0 "), "{text}");
}

/// `--executor ray` against a Ray head started on loopback only: the same numbers as the
/// local run.
#[test]
fn a_ray_sweep_gives_the_local_numbers() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let python = root.join(".venv/bin/python");
    if !has_module(&python, "ray") {
        return skip("ray", "the Ray executor test");
    }
    let ray = root.join(".venv/bin/ray");
    let dir = tempfile::tempdir().unwrap();
    write_sweep(dir.path());
    // A free port on loopback for the head.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let head = std::process::Command::new(&ray)
        .args([
            "start",
            "--head",
            "--node-ip-address=127.0.0.1",
            &format!("--port={port}"),
            "--num-cpus=2",
            "--include-dashboard=false",
            "--disable-usage-stats",
        ])
        .env("RAY_USAGE_STATS_ENABLED", "0")
        // Loopback only: no token (a cluster uses one, see the README).
        .env("RAY_AUTH_MODE", "disabled")
        .output()
        .unwrap();
    assert!(head.status.success(), "ray start: {}", stderr(&head));
    let address = format!("127.0.0.1:{port}");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_deer"))
        .args([
            "sweep",
            "sweep.toml",
            "--quiet",
            "--threads",
            "1",
            "--runs-dir",
            "ray",
            "--executor",
            "ray",
            "--address",
            &address,
        ])
        .current_dir(dir.path())
        .env("DEER_RAY_PYTHON", &python)
        .env("RAY_AUTH_MODE", "disabled")
        .output()
        .unwrap();
    let stop = std::process::Command::new(&ray)
        .arg("stop")
        .env("RAY_AUTH_MODE", "disabled")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}\n{}", stdout(&out), stderr(&out));
    assert!(stop.status.success(), "ray stop: {}", stderr(&stop));
    assert!(
        stdout(&out).contains("on the Ray cluster at 127.0.0.1"),
        "{}",
        stdout(&out)
    );
    let local = deer(
        &[
            "sweep",
            "sweep.toml",
            "--quiet",
            "--threads",
            "1",
            "--runs-dir",
            "local",
        ],
        dir.path(),
    );
    assert!(local.status.success(), "{}", stderr(&local));
    for cell in CELLS {
        assert_eq!(
            numbers(&dir.path().join("ray/grid").join(cell)),
            numbers(&dir.path().join("local/grid").join(cell)),
            "{cell}: Ray changed the numbers"
        );
    }
}

fn has_module(python: &Path, module: &str) -> bool {
    std::process::Command::new(python)
        .args(["-c", &format!("import {module}")])
        .output()
        .is_ok_and(|o| o.status.success())
}

/// Without the extra, a developer's run skips the test with a line saying how to run it;
/// CI (which installs the extras) fails instead.
fn skip(extra: &str, what: &str) {
    assert!(
        std::env::var_os("CI").is_none(),
        "CI must run {what}: install the extra with scripts/setup-python --extras {extra}"
    );
    eprintln!("skipped {what}: no `{extra}` in the venv (scripts/setup-python --extras {extra})");
}
