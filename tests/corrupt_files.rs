//! Corrupted copies of every kind of file deer reads back: a run's checkpoint (weights,
//! Adam moments, replay buffer, RNG and counters, the manifest itself, the run's
//! `spec.toml`), a dataset, and a pretrained model. Each copy gets one corruption (a bit
//! flipped at a seeded position, a cut, an emptied or deleted file, two files swapped, a
//! hand edit) and is then read as a user would (`deer resume`, `deer pretrain`,
//! `deer check`): every one must be refused with an error naming the file, and none may
//! panic, abort or train on.

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

mod common;

use std::path::Path;

use common::{deer, stderr};

/// One corrupted copy: a description, the file it names, and how to make it.
struct Corruption {
    what: String,
    file: String,
    apply: Box<dyn Fn(&Path) + Sync>,
}

/// Flips bit `bit` of byte `at` of `path`.
fn flip(path: &Path, at: usize, bit: u8) {
    let mut bytes = std::fs::read(path).unwrap();
    let at = at % bytes.len();
    bytes[at] ^= 1 << bit;
    std::fs::write(path, bytes).unwrap();
}

/// The files under `dir`, relative to it.
fn files(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        if path.is_dir() {
            out.extend(files(&path).into_iter().map(|f| format!("{name}/{f}")));
        } else {
            out.push(name);
        }
    }
    out.sort();
    out
}

/// `flips` bit flips, a cut to half, an emptied file and a deletion of each of `names`
/// (paths relative to the copied folder).
fn byte_corruptions(names: &[String], flips: usize, seed: u64) -> Vec<Corruption> {
    let mut next = common::splitmix(seed);
    let mut out = Vec::new();
    for name in names {
        for _ in 0..flips {
            let (at, bit) = (next() as usize, (next() % 8) as u8);
            let file = name.clone();
            out.push(Corruption {
                what: format!("{name}: bit {bit} of byte {at} (mod length) flipped"),
                file: name.clone(),
                apply: Box::new(move |dir| flip(&dir.join(&file), at, bit)),
            });
        }
        let file = name.clone();
        out.push(Corruption {
            what: format!("{name}: cut to half"),
            file: name.clone(),
            apply: Box::new(move |dir| {
                let path = dir.join(&file);
                let bytes = std::fs::read(&path).unwrap();
                std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
            }),
        });
        let file = name.clone();
        out.push(Corruption {
            what: format!("{name}: emptied"),
            file: name.clone(),
            apply: Box::new(move |dir| std::fs::write(dir.join(&file), b"").unwrap()),
        });
        let file = name.clone();
        out.push(Corruption {
            what: format!("{name}: deleted"),
            file: name.clone(),
            apply: Box::new(move |dir| std::fs::remove_file(dir.join(&file)).unwrap()),
        });
    }
    out
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let path = entry.unwrap().path();
        let target = to.join(path.file_name().unwrap());
        if path.is_dir() {
            copy_dir(&path, &target);
        } else if !path.ends_with("run.lock") {
            std::fs::copy(&path, &target).unwrap();
        }
    }
}

/// Applies each corruption to a fresh copy of `pristine`, reads the copy with `read`
/// (a `deer` command given the copy's path) and checks the refusal; the failures.
fn refusals(
    pristine: &Path,
    work: &Path,
    corruptions: &[Corruption],
    read: &(dyn Fn(&Path) -> std::process::Output + Sync),
) -> Vec<String> {
    let results = common::on_two_threads(corruptions, |i, c| {
        let copy = work.join(format!("copy{i}"));
        copy_dir(pristine, &copy);
        (c.apply)(&copy);
        let out = read(&copy);
        let text = stderr(&out);
        let base = Path::new(&c.file)
            .file_name()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        let outcome = match out.status.code() {
            Some(1 | 2) if text.contains(&base) && !text.contains("panicked") => None,
            Some(1 | 2) => Some(format!(
                "{}: the error does not name {base}:\n{text}",
                c.what
            )),
            Some(0) => Some(format!("{}: accepted\n{text}", c.what)),
            code => Some(format!(
                "{}: exit {code:?} (a panic or an abort)\n{text}",
                c.what
            )),
        };
        std::fs::remove_dir_all(&copy).unwrap();
        outcome
    });
    results.into_iter().flatten().collect()
}

const RUN_SPEC: &str = "kind = \"run\"\nseed = 3\n[env]\ntype = \"pendulum\"\n\
    [delay]\ntype = \"constant\"\ndelay = 2\n[encoder]\ntype = \"augmented\"\n\
    [agent]\ntype = \"sac\"\nhidden = [16, 16]\nbuffer_size = 1000\nbatch_size = 16\n\
    learning_starts = 50\n[train]\ntotal_steps = 400\nwarmup_steps = 50\n\
    checkpoint_every = 200\nlog_every = 100\n[eval]\nevery = 0\nepisodes = 1\n";

const DATASET_SPEC: &str = "kind = \"dataset\"\n[env]\ntype = \"pendulum\"\n\
    max_episode_steps = 20\n[[sources]]\npolicy = \"random\"\nepisodes = 6\n";

fn pretrain_spec(dataset: &Path) -> String {
    format!(
        "kind = \"pretrain\"\ndataset = {:?}\nmax_delay = 2\n[model]\nhidden = 8\n\
         embedding = 4\n[train]\nepochs = 1\nbatch_size = 16\n",
        dataset.display().to_string()
    )
}

#[test]
fn every_corrupted_copy_of_a_checkpoint_dataset_or_pretrained_model_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let work = root.join("work");
    // A run stopped at step 200 with a checkpoint, a dataset, a pretrained model.
    std::fs::write(root.join("run.toml"), RUN_SPEC).unwrap();
    let out = deer(&["run", "run.toml", "--quiet", "--stop-after", "200"], root);
    assert_eq!(out.status.code(), Some(75), "{}", stderr(&out));
    let run = root.join("runs/pendulum__sac-augmented__const2__s3");
    std::fs::write(root.join("data.toml"), DATASET_SPEC).unwrap();
    let dataset = root.join("data.safetensors");
    let out = deer(
        &[
            "collect",
            "data.toml",
            "--quiet",
            "--out",
            "data.safetensors",
        ],
        root,
    );
    assert!(out.status.success(), "{}", stderr(&out));
    std::fs::write(root.join("pretrain.toml"), pretrain_spec(&dataset)).unwrap();
    let out = deer(
        &[
            "pretrain",
            "pretrain.toml",
            "--quiet",
            "--out-dir",
            "pretrained",
        ],
        root,
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let model = std::fs::read_dir(root.join("pretrained"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();

    // The checkpoint: every file, swaps, edits of the counters and of the run's spec.
    let checkpoint_files: Vec<String> = files(&run.join("checkpoint"))
        .into_iter()
        .map(|f| format!("checkpoint/{f}"))
        .collect();
    assert!(checkpoint_files.len() >= 7, "{checkpoint_files:?}");
    let mut run_cases = byte_corruptions(&checkpoint_files, 10, 1);
    let swap = |a: &'static str, b: &'static str| Corruption {
        what: format!("{a} and {b} swapped"),
        file: a.into(),
        apply: Box::new(move |dir: &Path| {
            let (pa, pb, tmp) = (dir.join(a), dir.join(b), dir.join("swap.tmp"));
            std::fs::rename(&pa, &tmp).unwrap();
            std::fs::rename(&pb, &pa).unwrap();
            std::fs::rename(&tmp, &pb).unwrap();
        }),
    };
    let edit = |file: &'static str, from: &'static str, to: &'static str| Corruption {
        what: format!("{file}: `{from}` edited to `{to}`"),
        file: file.into(),
        apply: Box::new(move |dir: &Path| {
            let path = dir.join(file);
            let text = std::fs::read_to_string(&path).unwrap();
            assert!(text.contains(from), "{file} has no `{from}`:\n{text}");
            std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
        }),
    };
    run_cases.extend([
        swap(
            "checkpoint/critic.safetensors",
            "checkpoint/critic_target.safetensors",
        ),
        swap(
            "checkpoint/actor.safetensors",
            "checkpoint/critic.safetensors",
        ),
        edit(
            "checkpoint/trainer_state.json",
            "\"metrics_bytes\": ",
            "\"metrics_bytes\": 1",
        ),
        edit(
            "checkpoint/trainer_state.json",
            "\"steps\": ",
            "\"steps\": 1",
        ),
        edit("spec.toml", "policy_lr = 0.0003", "policy_lr = 0.000"),
        edit("spec.toml", "batch_size = 16", "batch_size = 17"),
    ]);
    let resume = |copy: &Path| deer(&["resume", copy.to_str().unwrap(), "--quiet"], root);
    let mut failures = refusals(&run, &work, &run_cases, &resume);

    // The dataset: read by `deer pretrain`.
    let data_dir = root.join("data");
    std::fs::create_dir_all(&data_dir).unwrap();
    std::fs::copy(&dataset, data_dir.join("data.safetensors")).unwrap();
    let data_cases = byte_corruptions(&["data.safetensors".to_string()], 40, 2);
    let pretrain = |copy: &Path| {
        let spec = copy.join("p.toml");
        std::fs::write(&spec, pretrain_spec(&copy.join("data.safetensors"))).unwrap();
        deer(
            &[
                "pretrain",
                spec.to_str().unwrap(),
                "--quiet",
                "--out-dir",
                copy.to_str().unwrap(),
            ],
            root,
        )
    };
    failures.extend(refusals(&data_dir, &work, &data_cases, &pretrain));

    // The pretrained model: read when `deer check` builds a `gru_seq2seq` encoder on it.
    // The files the loader reads (the folder's logs and summary are free to change).
    let model_files = ["SHA256SUMS", "model.safetensors", "model.toml"].map(String::from);
    assert!(model_files.iter().all(|f| model.join(f).is_file()));
    let model_cases = byte_corruptions(&model_files, 16, 3);
    let check = |copy: &Path| {
        let spec = copy.with_extension("toml");
        std::fs::write(
            &spec,
            format!(
                "[env]\ntype = \"pendulum\"\n[delay]\ntype = \"constant\"\ndelay = 2\n\
                 [encoder]\ntype = \"gru_seq2seq\"\ncheckpoint = {:?}\n",
                copy.display().to_string()
            ),
        )
        .unwrap();
        let out = deer(&["check", spec.to_str().unwrap()], root);
        std::fs::remove_file(&spec).unwrap();
        out
    };
    failures.extend(refusals(&model, &work, &model_cases, &check));

    let total = run_cases.len() + data_cases.len() + model_cases.len();
    println!(
        "corrupt files: {total} corrupted copies ({} of a checkpoint, {} of a dataset, {} of a \
         pretrained model), {} not refused",
        run_cases.len(),
        data_cases.len(),
        model_cases.len(),
        failures.len()
    );
    assert!(total >= 200, "only {total} cases");
    assert!(
        failures.is_empty(),
        "{} of {total} corrupted copies were not refused cleanly:\n{}",
        failures.len(),
        failures
            .iter()
            .take(8)
            .cloned()
            .collect::<Vec<_>>()
            .join("\n---\n")
    );
    // And the pristine copies are still read.
    let out = resume(&run);
    assert!(out.status.success(), "{}", stderr(&out));
}
