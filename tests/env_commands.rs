//! `deer env verify`, `deer bench env` and runs on MuJoCo and gymnasium envs, as a user
//! runs them (in a fresh folder, with nothing exported).

#![cfg(all(feature = "mujoco", feature = "python"))]
#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

mod common;

use std::process::Output;

use common::{deer, stderr, stdout};

fn text(out: &Output) -> (String, String) {
    (stdout(out), stderr(out))
}

#[test]
fn verify_reports_a_bit_identical_port() {
    let dir = tempfile::tempdir().unwrap();
    let out = deer(
        &["env", "verify", "hopper", "--steps", "200", "--seed", "3"],
        dir.path(),
    );
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(
        stdout.starts_with("hopper (native) vs gymnasium Hopper-v5: 200 steps"),
        "{stdout}"
    );
    let rewards = stdout
        .lines()
        .find(|l| l.trim_start().starts_with("rewards"))
        .unwrap();
    let words: Vec<&str> = rewards.split_whitespace().collect();
    assert_eq!(
        &words[..5],
        ["rewards", "200", "compared", "0", "differ"],
        "{stdout}"
    );
    assert!(stdout.contains("bit-identical: yes"), "{stdout}");
    // MuJoCo's log went through deer's logger, not into the user's folder.
    assert!(!dir.path().join("MUJOCO_LOG.TXT").exists());
}

#[test]
fn verify_rejects_unknown_names_and_envs_without_an_original() {
    let dir = tempfile::tempdir().unwrap();
    let out = deer(&["env", "verify", "half_chetah"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out).1.contains("did you mean `half_cheetah`?"),
        "{:?}",
        text(&out)
    );
    let out = deer(&["env", "verify", "index"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out).1.contains("not a port of a gymnasium env"),
        "{:?}",
        text(&out)
    );
}

#[test]
fn bench_env_prints_the_three_engines_side_by_side() {
    let dir = tempfile::tempdir().unwrap();
    let out = deer(
        &["bench", "env", "--steps", "300", "--repeats", "1"],
        dir.path(),
    );
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(
        stdout.contains("native") && stdout.contains("python+gym"),
        "{stdout}"
    );
    for id in ["HalfCheetah-v5", "Hopper-v5"] {
        let row = stdout.lines().find(|l| l.starts_with(id)).unwrap();
        let numbers: Vec<f64> = row
            .split_whitespace()
            .skip(1)
            .map(|v| v.trim_end_matches('x').parse().unwrap())
            .collect();
        assert_eq!(numbers.len(), 5, "{row}");
        assert!(numbers.iter().all(|&v| v > 0.0), "{row}");
    }
    assert!(!dir.path().join("MUJOCO_LOG.TXT").exists());
}

#[test]
fn the_same_spec_runs_natively_and_through_gymnasium() {
    let dir = tempfile::tempdir().unwrap();
    for (env, name) in [
        (
            "type = \"half_cheetah\"",
            "half_cheetah__random__const2__s0",
        ),
        (
            "type = \"gymnasium\"\nid = \"HalfCheetah-v5\"",
            "gym-HalfCheetah-v5__random__const2__s0",
        ),
    ] {
        let spec = format!(
            "seed = 0\n[env]\n{env}\n[delay]\ntype = \"constant\"\ndelay = 2\n[agent]\n\
             type = \"random\"\n[train]\ntotal_steps = 300\nwarmup_steps = 0\n[eval]\n\
             every = 300\nepisodes = 1\n"
        );
        std::fs::write(dir.path().join("run.toml"), spec).unwrap();
        let out = deer(&["run", "run.toml", "--quiet"], dir.path());
        assert!(out.status.success(), "{:?}", text(&out));
        let summary =
            std::fs::read_to_string(dir.path().join("runs").join(name).join("summary.json"));
        assert!(summary.unwrap().contains("\"status\": \"completed\""));
    }
}
