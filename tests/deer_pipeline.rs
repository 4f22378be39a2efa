//! DEER end to end through the CLI on a tiny budget: an inline pretraining spec whose
//! dataset has an expert source builds the expert, the dataset and the seq2seq as cached
//! artifacts on the first run; later runs (another seed, the DOLPS encoder) reuse them.

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

mod common;

use common::{deer, metrics_without_timings, stderr, stdout};

/// A DEER run spec on Pendulum at constant delay 2 with `encoder` (`gru_seq2seq` or
/// `predicted_state`) and a pretraining small enough for a test.
fn spec(encoder: &str, seed: u64) -> String {
    format!(
        r#"seed = {seed}
[env]
type = "pendulum"
[delay]
type = "constant"
delay = 2
[encoder]
type = "{encoder}"
[encoder.pretrain]
max_delay = 3
[encoder.pretrain.model]
hidden = 8
embedding = 4
[encoder.pretrain.train]
epochs = 2
batches_per_epoch = 4
batch_size = 16
validation_pairs = 64
[encoder.pretrain.collect.env]
type = "pendulum"
[[encoder.pretrain.collect.sources]]
policy = "random"
episodes = 3
[[encoder.pretrain.collect.sources]]
policy = "expert"
episodes = 1
[encoder.pretrain.collect.sources.train]
seed = 5
[encoder.pretrain.collect.sources.train.env]
type = "pendulum"
[encoder.pretrain.collect.sources.train.agent]
type = "random"
[encoder.pretrain.collect.sources.train.train]
total_steps = 200
[encoder.pretrain.collect.sources.train.eval]
every = 0
episodes = 1
[agent]
type = "sac"
hidden = [16, 16]
batch_size = 32
learning_starts = 100
[train]
total_steps = 300
warmup_steps = 100
[eval]
every = 0
episodes = 1
"#
    )
}

#[test]
fn stages_are_built_once_and_reused_by_other_seeds_and_encoders() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("deer.toml"), spec("gru_seq2seq", 1)).unwrap();
    std::fs::write(dir.path().join("deer2.toml"), spec("gru_seq2seq", 2)).unwrap();
    std::fs::write(dir.path().join("dolps.toml"), spec("predicted_state", 1)).unwrap();
    // The encoder's name since it runs any model; `gru_seq2seq` is its former one.
    std::fs::write(
        dir.path().join("new-name.toml"),
        spec("pretrained_seq2seq", 1),
    )
    .unwrap();

    // Before any run, check says what a run would build first.
    let out = deer(&["check", "deer.toml"], dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stdout(&out).contains("which `deer run` builds first"),
        "{}",
        stdout(&out)
    );

    let out = deer(&["run", "deer.toml"], dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    let log = stderr(&out);
    for stage in [
        "expert: building",
        "dataset: building",
        "pretrained seq2seq: building",
    ] {
        assert!(log.contains(stage), "{stage} missing from:\n{log}");
    }
    assert!(
        stdout(&out).contains("final eval return"),
        "{}",
        stdout(&out)
    );
    let artifacts = dir.path().join(".deer/artifacts");
    let mut kinds: Vec<String> = std::fs::read_dir(&artifacts)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|name| name != deer::artifacts::LOCKS_DIR)
        .collect();
    kinds.sort();
    assert_eq!(kinds.len(), 3, "{kinds:?}");
    assert!(kinds[0].starts_with("dataset-") && kinds[1].starts_with("expert-"));
    assert!(kinds[2].starts_with("seq2seq-"));
    let seq2seq = artifacts.join(&kinds[2]);
    for file in [
        "model.safetensors",
        "model.toml",
        "metrics.csv",
        "summary.json",
        "artifact.toml",
    ] {
        assert!(seq2seq.join(file).is_file(), "{file} missing");
    }
    let metrics = std::fs::read_to_string(seq2seq.join("metrics.csv")).unwrap();
    assert!(metrics.contains("pretrain/val_mse_d3"), "{metrics}");

    // Another seed, the DOLPS encoder and DEER's encoder under its new name reuse every
    // stage.
    for spec in ["deer2.toml", "dolps.toml", "new-name.toml"] {
        let out = deer(&["run", spec], dir.path());
        assert!(out.status.success(), "{spec}: {}", stderr(&out));
        let log = stderr(&out);
        assert!(
            log.contains("pretrained seq2seq: reusing"),
            "{spec}:\n{log}"
        );
        assert!(!log.contains("building"), "{spec}:\n{log}");
    }
    assert!(
        dir.path()
            .join("runs/pendulum__sac-gru_seq2seq__const2__s2")
            .is_dir()
    );
    assert!(
        dir.path()
            .join("runs/pendulum__sac-predicted_state__const2__s1")
            .is_dir()
    );
    let out = deer(&["check", "deer.toml"], dir.path());
    assert!(
        stdout(&out).contains("encoder: gru_seq2seq (dim 8)"),
        "{}",
        stdout(&out)
    );
    // One encoder under two names: the same numbers, in runs named as each spec says.
    let runs = dir.path().join("runs");
    assert_eq!(
        metrics_without_timings(&runs.join("pendulum__sac-pretrained_seq2seq__const2__s1")),
        metrics_without_timings(&runs.join("pendulum__sac-gru_seq2seq__const2__s1"))
    );
}

#[test]
fn a_pretraining_spec_with_both_or_no_data_sources_is_a_usage_error() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("p.toml"), "max_delay = 2\n").unwrap();
    let out = deer(&["pretrain", "p.toml"], dir.path());
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("either `dataset`"),
        "{}",
        stderr(&out)
    );
    let text = "dataset = \"d.safetensors\"\n[collect.env]\ntype = \"pendulum\"\n[[collect.sources]]\npolicy = \"random\"\nepisodes = 1\n";
    std::fs::write(dir.path().join("p.toml"), text).unwrap();
    let out = deer(&["pretrain", "p.toml"], dir.path());
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
}

#[test]
fn pretrain_writes_per_delay_errors_and_a_checkpoint_from_a_collected_file() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("data.toml"),
        "[env]\ntype = \"pendulum\"\n[[sources]]\npolicy = \"random\"\nepisodes = 4\n",
    )
    .unwrap();
    let out = deer(&["collect", "data.toml", "--quiet"], dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    std::fs::write(
        dir.path().join("p.toml"),
        "dataset = \"datasets/data.safetensors\"\nmax_delay = 3\n[model]\nhidden = 8\n\
         embedding = 4\n[train]\nepochs = 2\nbatches_per_epoch = 3\nbatch_size = 16\n",
    )
    .unwrap();
    let out = deer(&["pretrain", "p.toml", "--quiet"], dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    let text = stdout(&out);
    assert!(
        text.contains("pretrained seq2seq: pretrained/data__k8__d3__s0"),
        "{text}"
    );
    assert!(text.contains("validation MSE by delay: d=1 "), "{text}");
    let folder = dir.path().join("pretrained/data__k8__d3__s0");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(folder.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["epochs"].as_array().unwrap().len(), 2);
    assert_eq!(
        summary["epochs"][0]["val_mse_by_delay"]
            .as_array()
            .unwrap()
            .len(),
        3
    );
    assert!(folder.join("model.safetensors").is_file());
    // The checkpoint drives a DEER run through `checkpoint = ...`.
    std::fs::write(
        dir.path().join("run.toml"),
        "[env]\ntype = \"pendulum\"\n[delay]\ntype = \"constant\"\ndelay = 3\n[encoder]\n\
         type = \"gru_seq2seq\"\ncheckpoint = \"pretrained/data__k8__d3__s0\"\n[agent]\n\
         type = \"random\"\n[train]\ntotal_steps = 50\n[eval]\nevery = 0\nepisodes = 1\n",
    )
    .unwrap();
    let out = deer(&["run", "run.toml", "--quiet"], dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    // A delay beyond what it was pretrained for is refused.
    let longer = std::fs::read_to_string(dir.path().join("run.toml"))
        .unwrap()
        .replace("delay = 3", "delay = 5");
    std::fs::write(dir.path().join("run.toml"), longer).unwrap();
    let out = deer(&["run", "run.toml", "--quiet"], dir.path());
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("pretrained for delays up to 3"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn a_normalised_pretraining_keeps_its_statistics_and_probe_scores_each_representation() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("data.toml"),
        "[env]\ntype = \"pendulum\"\n[[sources]]\npolicy = \"random\"\nepisodes = 8\n",
    )
    .unwrap();
    let out = deer(&["collect", "data.toml", "--quiet"], dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    std::fs::write(
        dir.path().join("p.toml"),
        "dataset = \"datasets/data.safetensors\"\nmax_delay = 3\nvalidation_fraction = 0.25\n\
         normalize_states = true\n[model]\nhidden = 8\nembedding = 4\n[train]\nepochs = 1\n\
         batches_per_epoch = 3\nbatch_size = 16\n",
    )
    .unwrap();
    let out = deer(&["pretrain", "p.toml", "--quiet"], dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    let folder = "pretrained/data__k8__d3__s0";
    let info = std::fs::read_to_string(dir.path().join(folder).join("model.toml")).unwrap();
    let info: toml::Table = toml::from_str(&info).unwrap();
    let stats = info["normalization"].as_table().unwrap();
    assert_eq!(stats["mean"].as_array().unwrap().len(), 3, "{stats:?}");
    // Pendulum's angular velocity spreads over several units, cos and sin within 1.
    let std: Vec<f64> = stats["std"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_float().unwrap())
        .collect();
    assert!(std[2] > 1.0 && std[0] < 1.0, "{std:?}");
    let out = deer(
        &["probe", folder, "--states", "400", "--csv", "probe.csv"],
        dir.path(),
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let text = stdout(&out);
    assert!(text.contains("the 2 episodes"), "{text}");
    assert!(text.contains("states normalised"), "{text}");
    let r2 = |label: &str| -> Vec<f64> {
        let line = text
            .lines()
            .find(|l| l.starts_with(label) && l[label.len()..].starts_with(' '))
            .unwrap();
        line[label.len()..]
            .split_whitespace()
            .skip(1)
            .map(|v| v.parse().unwrap())
            .collect()
    };
    for label in [
        "pretrained_seq2seq (DEER)",
        "predicted_state (DOLPS)",
        "predicted_state (DOLPS), as is",
        "augmented (SACAS)",
        "received state",
        "received state, as is",
    ] {
        let scores = r2(label);
        assert_eq!(scores.len(), 4, "{label}: d=1..3 and the mean:\n{text}");
        assert!(scores.iter().all(|v| *v <= 1.0), "{label}: {scores:?}");
    }
    // One step of 0.05 s later, the state is nearly a linear function of the received one;
    // the augmented state holds the received state and the actions, so it is no worse.
    let (received, augmented) = (r2("received state"), r2("augmented (SACAS)"));
    assert!(received[0] > 0.8, "{received:?}");
    // A regression from s_t can take s_t itself, so it scores no worse than s_t as is.
    let as_is = r2("received state, as is");
    assert!(received[0] >= as_is[0] - 0.02, "{received:?} vs {as_is:?}");
    assert!(
        augmented[0] >= received[0] - 0.02,
        "{augmented:?} vs {received:?}"
    );
    let csv = std::fs::read_to_string(dir.path().join("probe.csv")).unwrap();
    assert!(
        csv.starts_with("representation,dim,delay,state_dim,r2\n"),
        "{csv}"
    );
    assert_eq!(csv.lines().count(), 1 + 6 * 3 * (1 + 3));
    assert!(csv.contains("\n\"received state, as is\",3,1,,"), "{csv}");
    // An encoder without a pretraining needs --dataset to be probed.
    std::fs::write(
        dir.path().join("run.toml"),
        "[env]\ntype = \"pendulum\"\n[delay]\ntype = \"constant\"\ndelay = 2\n[encoder]\n\
         type = \"augmented\"\n",
    )
    .unwrap();
    let out = deer(&["probe", "run.toml"], dir.path());
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("--dataset"), "{}", stderr(&out));
    let out = deer(
        &[
            "probe",
            "run.toml",
            "--dataset",
            "datasets/data.safetensors",
            "--states",
            "400",
        ],
        dir.path(),
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stdout(&out).contains("every episode of"),
        "{}",
        stdout(&out)
    );
}

/// An online-DEER run on Pendulum under random drops, refit every 100 steps.
const ONLINE: &str = r#"seed = 3
[env]
type = "pendulum"
[delay]
type = "random_dropping"
d_i = 1
d_m = 2
mu = 0.4
[encoder]
type = "online_seq2seq"
refit_every = 100
[encoder.model]
hidden = 8
embedding = 4
[encoder.train]
epochs = 1
batches_per_epoch = 3
batch_size = 16
[agent]
type = "sac"
hidden = [16, 16]
batch_size = 32
learning_starts = 100
[train]
total_steps = 400
warmup_steps = 100
checkpoint_every = 200
[eval]
every = 0
episodes = 1
"#;

#[test]
fn online_deer_refits_on_its_own_interaction_and_resumes_exactly() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("online.toml"), ONLINE).unwrap();
    let out = deer(
        &["run", "online.toml", "--quiet", "--runs-dir", "whole"],
        dir.path(),
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let run = "pendulum__sac-online_seq2seq__rd1-2-0.4__s3";
    let whole = metrics_without_timings(&dir.path().join("whole").join(run));
    let refits: Vec<&String> = whole
        .iter()
        .filter(|l| l.contains("encoder/refit_val_mse"))
        .collect();
    // No episode has ended by step 100, so the first refit with data is at step 200.
    assert_eq!(refits.len(), 3, "{refits:?}");
    assert!(refits[0].starts_with("200,"), "{refits:?}");
    assert!(refits.iter().all(|l| !l.ends_with("NaN")), "{refits:?}");

    // Stopped at the episode end after step 200 and resumed: the same numbers.
    let out = deer(
        &[
            "run",
            "online.toml",
            "--quiet",
            "--runs-dir",
            "split",
            "--stop-after",
            "200",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(75), "{}", stderr(&out));
    let folder = dir.path().join("split").join(run);
    let out = deer(&["resume", folder.to_str().unwrap(), "--quiet"], dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(metrics_without_timings(&folder), whole);
}
