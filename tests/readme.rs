//! The README's examples stay true: its run spec parses and builds, and its sweep file
//! expands into the cells it describes.

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use deer::{RunSpec, SweepSpec};

fn toml_blocks() -> Vec<&'static str> {
    let readme = include_str!("../README.md");
    readme
        .split("```toml\n")
        .skip(1)
        .map(|rest| rest.split("```").next().unwrap())
        .collect()
}

#[test]
fn the_readme_run_spec_parses_and_builds() {
    let runs: Vec<&str> = toml_blocks()
        .into_iter()
        .filter(|b| b.starts_with("kind = \"run\""))
        .collect();
    assert_eq!(runs.len(), 1, "one run spec example in the README");
    let spec = RunSpec::from_toml_str(runs[0], "README.md").unwrap();
    spec.build().unwrap();
    assert_eq!(spec.run_name(), "pendulum__random-augmented__rd2-4-0.4__s1");
}

#[test]
fn the_readme_sweep_file_expands_as_it_says() {
    let sweeps: Vec<&str> = toml_blocks()
        .into_iter()
        .filter(|b| b.starts_with("kind = \"sweep\""))
        .collect();
    assert_eq!(sweeps.len(), 1, "one sweep example in the README");
    // Its base path is written as from a file in configs/paper/.
    let folder = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/paper");
    let sweep = SweepSpec::from_toml_str(sweeps[0], "README.md", "x", &folder).unwrap();
    let cells = sweep.cells().unwrap();
    assert_eq!(cells.len(), 2 * 2 * 2 * 3);
    assert_eq!(cells[0].name, "sacas__const4__batch_size-128__s1");
    let long = cells
        .iter()
        .find(|c| c.name == "dcac__drop__batch_size-128__s1")
        .unwrap();
    let spec = RunSpec::from_toml_str(&long.spec, "cell").unwrap();
    assert_eq!(spec.train.total_steps, 200_000, "the [[when]] override");
    assert_eq!(spec.agent.label(), "dcac");
}
