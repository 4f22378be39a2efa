//! Every shipped config and every committed results cell (`results/*/cells/*.toml`) still
//! parses, and names the same cached artifacts: the keys of its experts, datasets and
//! pretrained models (`ArtifactStore::key` of each stage's spec) are compared with the
//! committed list `tests/data/artifact_keys.txt`. A change of a spec's serialised form (a
//! renamed field, a new default) changes keys, so a cached stage would be built again and a
//! committed result would no longer name its inputs: such a change must be deliberate. Run
//! with `DEER_BLESS_ARTIFACT_KEYS=1` to write the list anew, and say why in the commit.
//! (IQL's offline stage is keyed by its data's key and the feature size, known only when
//! the run builds its encoder; its data's keys are listed.)

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

mod common;

use std::path::{Path, PathBuf};

use deer::encoders::pretrain::PretrainSpec;
use deer::spec_file::SpecKind;
use deer::{DatasetSpec, RunSpec, SweepSpec};

const KEY_LIST: &str = "tests/data/artifact_keys.txt";

/// The artifact keys a run spec names: its encoder's `[encoder.pretrain]` (with that
/// pretraining's dataset and experts) and its `[offline.collect]` data.
fn run_keys(spec: &RunSpec, origin: &str) -> Vec<String> {
    let mut keys = Vec::new();
    let resolved: toml::Table = toml::from_str(&spec.to_toml().unwrap()).unwrap();
    let pretrain = resolved
        .get("encoder")
        .and_then(|e| e.get("pretrain"))
        .and_then(|p| p.as_table());
    if let Some(table) = pretrain {
        let text = toml::to_string(table).unwrap();
        let pretrain = PretrainSpec::from_toml_str(&text, origin).unwrap();
        keys.extend(pretrain.artifact_keys().unwrap());
    }
    if let Some(collect) = spec.offline.as_ref().and_then(|o| o.collect.as_ref()) {
        keys.extend(collect.artifact_keys().unwrap());
    }
    keys
}

/// `name: key key ...` for one spec file (a sweep gives a line per cell).
fn lines_of(path: &Path, name: &str) -> Vec<String> {
    let origin = path.display().to_string();
    let text = std::fs::read_to_string(path).unwrap();
    let line = |what: String, keys: Vec<String>| format!("{what}: {}", keys.join(" "));
    match deer::spec_file::declared_kind(&text, &origin).unwrap() {
        Some(SpecKind::Dataset) => {
            let spec = DatasetSpec::from_toml_str(&text, &origin).unwrap();
            vec![line(name.into(), spec.artifact_keys().unwrap())]
        }
        Some(SpecKind::Pretrain) => {
            let spec = PretrainSpec::from_toml_str(&text, &origin).unwrap();
            vec![line(name.into(), spec.artifact_keys().unwrap())]
        }
        Some(SpecKind::Sweep) => {
            let folder = path.parent().unwrap();
            let sweep = SweepSpec::from_toml_str(&text, &origin, "sweep", folder).unwrap();
            sweep
                .cells()
                .unwrap()
                .iter()
                .map(|cell| {
                    let spec = RunSpec::from_toml_str(&cell.spec, &cell.name).unwrap();
                    line(format!("{name}#{}", cell.name), run_keys(&spec, &cell.name))
                })
                .collect()
        }
        Some(SpecKind::Run) | None => {
            let spec = RunSpec::from_toml_str(&text, &origin).unwrap();
            vec![line(name.into(), run_keys(&spec, &origin))]
        }
    }
}

/// The shipped configs and the committed results cells, as paths from the repository root.
fn spec_files(root: &Path) -> Vec<PathBuf> {
    let mut files = common::shipped_configs();
    for results in std::fs::read_dir(root.join("results")).unwrap() {
        let cells = results.unwrap().path().join("cells");
        if let Ok(entries) = std::fs::read_dir(&cells) {
            files.extend(
                entries
                    .map(|e| e.unwrap().path())
                    .filter(|p| common::buildable(&std::fs::read_to_string(p).unwrap())),
            );
        }
    }
    files.retain(|p| p.extension().is_some_and(|e| e == "toml"));
    files.sort();
    files
}

#[test]
fn every_shipped_spec_names_the_artifacts_it_named_before() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut lines = Vec::new();
    for path in spec_files(root) {
        let name = path.strip_prefix(root).unwrap().display().to_string();
        lines.extend(lines_of(&path, &name));
    }
    let listed = root.join(KEY_LIST);
    if std::env::var_os("DEER_BLESS_ARTIFACT_KEYS").is_some() {
        std::fs::create_dir_all(listed.parent().unwrap()).unwrap();
        std::fs::write(&listed, lines.join("\n") + "\n").unwrap();
        return;
    }
    let expected = std::fs::read_to_string(&listed).unwrap();
    // A build without MuJoCo or Python checks the specs it can build (the Pendulum ones).
    let expected: Vec<&str> = expected
        .lines()
        .filter(|l| {
            let file = l.split([':', '#']).next().unwrap();
            cfg!(all(feature = "mujoco", feature = "python"))
                || lines
                    .iter()
                    .any(|m| m.split([':', '#']).next().unwrap() == file)
        })
        .collect();
    let changed: Vec<String> = expected
        .iter()
        .filter(|l| !lines.iter().any(|m| m == *l))
        .map(|l| format!("listed: {l}"))
        .chain(
            lines
                .iter()
                .filter(|m| !expected.contains(&m.as_str()))
                .map(|m| format!("now:    {m}")),
        )
        .collect();
    assert!(
        changed.is_empty(),
        "{} specs name other artifacts than {KEY_LIST} lists:\n{}",
        changed.len() / 2,
        changed.join("\n")
    );
}
