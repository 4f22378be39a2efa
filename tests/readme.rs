//! The README's examples stay true: its run spec parses and builds.

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use deer::RunSpec;

#[test]
fn the_readme_run_spec_parses_and_builds() {
    let readme = include_str!("../README.md");
    let blocks: Vec<&str> = readme
        .split("```toml\n")
        .skip(1)
        .map(|rest| rest.split("```").next().unwrap())
        .collect();
    assert_eq!(blocks.len(), 1, "one run spec example in the README");
    let spec = RunSpec::from_toml_str(blocks[0], "README.md").unwrap();
    spec.build().unwrap();
    assert_eq!(spec.run_name(), "pendulum__random-augmented__rd2-4-0.4__s1");
}
