//! The documentation's examples stay true: the README's run spec parses and builds, the
//! sweep file of docs/sweeps.md expands into the cells it describes, every TOML block in
//! docs/ parses, and no relative link in the README, ARCHITECTURE.md, docs/, the results
//! index, the changelog or the plugin guide points at a file that is not there.

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use std::path::{Path, PathBuf};

use deer::{RunSpec, SweepSpec};

/// The repository root.
const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// The bodies of the ```toml blocks of a Markdown text.
fn toml_blocks(markdown: &str) -> Vec<&str> {
    markdown
        .split("```toml\n")
        .skip(1)
        .map(|rest| rest.split("```").next().unwrap())
        .collect()
}

/// The folder the sweep examples' `base` paths are written from: configs/paper/.
fn sweep_folder() -> PathBuf {
    Path::new(ROOT).join("configs/paper")
}

/// The Markdown files of docs/, sorted, read at test time.
fn docs_files() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/docs"))
        .unwrap()
        .map(|entry| entry.unwrap().path())
        .filter(|path| path.extension().is_some_and(|ext| ext == "md"))
        .collect();
    files.sort();
    files
}

/// A file's path relative to the repository root, for messages.
fn shown(path: &Path) -> String {
    path.strip_prefix(ROOT)
        .unwrap_or(path)
        .display()
        .to_string()
}

#[test]
fn the_readme_run_spec_parses_and_builds() {
    let runs: Vec<&str> = toml_blocks(include_str!("../README.md"))
        .into_iter()
        .filter(|b| b.starts_with("kind = \"run\""))
        .collect();
    assert_eq!(runs.len(), 1, "one run spec example in the README");
    let spec = RunSpec::from_toml_str(runs[0], "README.md").unwrap();
    spec.build().unwrap();
    assert_eq!(spec.run_name(), "pendulum__random-augmented__rd2-4-0.4__s1");
}

#[test]
fn the_sweeps_page_sweep_file_expands_as_it_says() {
    let sweeps: Vec<&str> = toml_blocks(include_str!("../docs/sweeps.md"))
        .into_iter()
        .filter(|b| b.starts_with("kind = \"sweep\""))
        .collect();
    assert_eq!(sweeps.len(), 1, "one sweep example in docs/sweeps.md");
    // Its base path is written as from a file in configs/paper/.
    let folder = sweep_folder();
    let sweep = SweepSpec::from_toml_str(sweeps[0], "docs/sweeps.md", "x", &folder).unwrap();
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

#[test]
fn every_toml_block_in_docs_parses() {
    let files = docs_files();
    assert!(!files.is_empty(), "docs/ holds Markdown files");
    let mut blocks = 0;
    for path in &files {
        let origin = shown(path);
        let text = std::fs::read_to_string(path).unwrap();
        let found = toml_blocks(&text);
        blocks += found.len();
        for block in found {
            if block.starts_with("kind = \"run\"") {
                // Parsed only: building one can need a pretrained model that a run makes
                // first (the README's run spec is built, above).
                let spec = RunSpec::from_toml_str(block, &origin)
                    .unwrap_or_else(|e| panic!("{origin}: a run spec that does not parse: {e}"));
                assert!(!spec.run_name().is_empty());
            } else if block.starts_with("kind = \"sweep\"") {
                let sweep = SweepSpec::from_toml_str(block, &origin, "x", &sweep_folder())
                    .unwrap_or_else(|e| panic!("{origin}: a sweep that does not parse: {e}"));
                let cells = sweep
                    .cells()
                    .unwrap_or_else(|e| panic!("{origin}: a sweep that does not expand: {e}"));
                assert!(!cells.is_empty(), "{origin}: a sweep without cells");
            } else {
                // No TOML parser among the dev-dependencies reads a bare fragment (a lone
                // `[delay]` table, say), so a ```toml block in docs/ is a whole run or sweep
                // spec, checked above; a fragment goes in a plain ``` block.
                panic!(
                    "{origin}: a ```toml block that is neither a run spec nor a sweep file \
                     (write a fragment in a plain ``` block):\n{block}"
                );
            }
        }
    }
    assert!(blocks > 0, "docs/ holds TOML examples");
}

/// The relative link targets of a Markdown text, outside fenced code blocks: what stands
/// between `](` and `)`, less a `#fragment`. Web, mail and same-page links are left out.
fn relative_links(markdown: &str) -> Vec<&str> {
    let mut links = Vec::new();
    let mut in_code = false;
    for line in markdown.lines() {
        if line.trim_start().starts_with("```") {
            in_code = !in_code;
            continue;
        }
        if in_code {
            continue;
        }
        let mut rest = line;
        while let Some(at) = rest.find("](") {
            rest = &rest[at + 2..];
            let Some(end) = rest.find(')') else {
                break;
            };
            let target = rest[..end].split_whitespace().next().unwrap_or("");
            rest = &rest[end..];
            let external = ["http:", "https:", "mailto:", "#"];
            if target.is_empty() || external.iter().any(|p| target.starts_with(p)) {
                continue;
            }
            links.push(target.split_once('#').map_or(target, |(path, _)| path));
        }
    }
    links
}

#[test]
fn no_relative_link_in_the_docs_is_broken() {
    let mut files = vec![
        Path::new(ROOT).join("README.md"),
        Path::new(ROOT).join("ARCHITECTURE.md"),
        Path::new(ROOT).join("results/README.md"),
        Path::new(ROOT).join("CHANGELOG.md"),
        Path::new(ROOT).join("plugins/deer-plugin-example/README.md"),
    ];
    let docs = docs_files();
    assert!(!docs.is_empty(), "docs/ holds Markdown files");
    files.extend(docs);
    let mut broken = Vec::new();
    let mut checked = 0;
    for path in &files {
        let text = std::fs::read_to_string(path).unwrap();
        let folder = path.parent().unwrap();
        let links = relative_links(&text);
        checked += links.len();
        for target in links {
            if !folder.join(target).exists() {
                broken.push(format!("{}: {target}", shown(path)));
            }
        }
    }
    assert!(checked > 0, "the docs hold relative links");
    assert!(
        broken.is_empty(),
        "{} broken relative links:\n{}",
        broken.len(),
        broken.join("\n")
    );
}
