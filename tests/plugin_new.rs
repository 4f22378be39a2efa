//! `deer plugin new`: each kind's crate (agent, encoder, delay, env, model) builds and passes
//! its own tests as generated, its `deer` binary lists the plugin, `--type` names it, a crate
//! made `--no-default-features` builds without MuJoCo and Python, and bad requests write
//! nothing.
//!
//! The crates build with this workspace's target folder (their profiles match deer's, so
//! the dependencies' builds are reused), offline, with the copy of deer's lock file.

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use std::path::{Path, PathBuf};
use std::process::Command;

fn deer() -> Command {
    Command::new(env!("CARGO_BIN_EXE_deer"))
}

/// This workspace's target folder (`CARGO_TARGET_TMPDIR` is its `tmp/`).
fn target_dir() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// `cargo <args>` in `dir` with the shared target folder; panics with its output on failure.
fn cargo(dir: &Path, args: &[&str]) -> String {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args(args)
        .arg("--offline")
        .current_dir(dir)
        .env("CARGO_TARGET_DIR", target_dir())
        .env_remove("CARGO_MANIFEST_DIR")
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.status.success(),
        "cargo {args:?} in {}:\n{text}",
        dir.display()
    );
    text
}

#[test]
fn every_kind_builds_passes_its_tests_and_lists_itself() {
    let dir = tempfile::tempdir().unwrap();
    // Names that are, or end in, the kind's own word, or name a type the skeletons use: the
    // generated types must not collide with deer's traits.
    // A model is pretrained by its test's run and encodes for it; `--type` names the plugin
    // apart from its crate.
    for (kind, name, type_name) in [
        ("agent", "agent", None),
        ("encoder", "state", None),
        ("delay", "jitter-delay", None),
        ("env", "step", None),
        ("model", "my-model", Some("mean_model")),
    ] {
        let mut args = vec!["plugin", "new", name, kind_flag(kind)];
        if let Some(t) = type_name {
            args.extend(["--type", t]);
        }
        let out = deer()
            .args(&args)
            .arg("--dir")
            .arg(dir.path())
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let krate = dir.path().join(name);
        for file in [
            "Cargo.toml",
            "Cargo.lock",
            "build.rs",
            ".cargo/config.toml",
            "src/lib.rs",
        ] {
            assert!(krate.join(file).is_file(), "{kind}: {file} missing");
        }
        let tests = cargo(&krate, &["test"]);
        assert!(tests.contains("2 passed"), "{kind}: {tests}");
        let bin = target_dir().join(format!("debug/deer-{name}"));
        let list = Command::new(&bin).arg("list").output().unwrap();
        let listed = String::from_utf8_lossy(&list.stdout);
        let type_name = type_name.map_or_else(|| name.replace('-', "_"), str::to_string);
        assert!(listed.contains(&type_name), "{kind}: {listed}");
    }
}

/// `--kind` for a kind's name.
fn kind_flag(kind: &str) -> &'static str {
    match kind {
        "agent" => "--agent",
        "encoder" => "--encoder",
        "delay" => "--delay",
        "env" => "--env",
        _ => "--model",
    }
}

#[test]
fn a_crate_without_deer_s_default_features_builds_without_mujoco_and_python() {
    let dir = tempfile::tempdir().unwrap();
    let out = deer()
        .args([
            "plugin",
            "new",
            "plain-env",
            "--env",
            "--no-default-features",
            "--dir",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let krate = dir.path().join("plain-env");
    let manifest = std::fs::read_to_string(krate.join("Cargo.toml")).unwrap();
    assert!(manifest.contains("default-features = false"), "{manifest}");
    let build = std::fs::read_to_string(krate.join("build.rs")).unwrap();
    assert!(
        build.contains("mujoco: false") && build.contains("python: false"),
        "{build}"
    );
    let tests = cargo(&krate, &["test"]);
    assert!(tests.contains("2 passed"), "{tests}");
    // deer without its default features has no MuJoCo envs: the plugin's deer lists none.
    let list = Command::new(target_dir().join("debug/deer-plain-env"))
        .arg("list")
        .output()
        .unwrap();
    let listed = String::from_utf8_lossy(&list.stdout);
    assert!(
        listed.contains("plain_env") && !listed.contains("half_cheetah"),
        "{listed}"
    );
}

#[test]
fn bad_requests_are_refused_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let run = |args: &[&str]| {
        let out = deer()
            .args(args)
            .arg("--dir")
            .arg(dir.path())
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).to_string(),
        )
    };
    let (code, err) = run(&["plugin", "new", "Bad Name", "--agent"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("lowercase"), "{err}");
    let (code, err) = run(&["plugin", "new", "sac", "--agent"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("already registered"), "{err}");
    // Exactly one kind.
    let (code, _) = run(&["plugin", "new", "two", "--agent", "--env"]);
    assert_eq!(code, Some(2));
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    // An existing folder is left as it is.
    std::fs::create_dir(dir.path().join("taken")).unwrap();
    std::fs::write(dir.path().join("taken/keep.txt"), "mine").unwrap();
    let (code, err) = run(&["plugin", "new", "taken", "--delay"]);
    assert_eq!(code, Some(2), "{err}");
    assert_eq!(
        std::fs::read_to_string(dir.path().join("taken/keep.txt")).unwrap(),
        "mine"
    );
}
