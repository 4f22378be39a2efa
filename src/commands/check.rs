//! `deer check`: validate a run, dataset or pretraining spec without running it.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use super::output::print_lines;
use crate::spec_file::SpecKind;
use crate::{Error, RunSpec};

/// Validate a spec: a run spec (parse it and build every component, without running),
/// a dataset spec or a pretraining spec (parse and check it).
#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// The run spec (TOML).
    spec: PathBuf,
}

impl CheckArgs {
    /// Checks the spec and prints what it resolves to.
    pub fn execute(self) -> crate::Result<ExitCode> {
        check(&self.spec).map(|()| ExitCode::SUCCESS)
    }
}

/// What kind of spec a file holds: the `kind = "..."` it declares; a file that declares
/// none (written before specs declared their kind) is read by its top-level keys, a dataset
/// spec having `sources`, a pretraining spec `dataset` or `collect`, a run spec neither.
fn spec_kind(path: &Path) -> crate::Result<SpecKind> {
    let origin = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::spec(format!("cannot read the spec {origin}: {e}")))?;
    if let Some(kind) = crate::spec_file::declared_kind(&text, &origin)? {
        return Ok(kind);
    }
    let root: toml::Table = toml::from_str(&text).map_err(|e| {
        Error::spec(format!(
            "{origin}: invalid TOML: {}",
            e.to_string().trim_end()
        ))
    })?;
    Ok(if root.contains_key("sources") {
        SpecKind::Dataset
    } else if root.contains_key("dataset") || root.contains_key("collect") {
        SpecKind::Pretrain
    } else {
        SpecKind::Run
    })
}

/// A line for each input a spec needs that another command makes first.
fn needs_first(missing: Vec<String>) -> impl Iterator<Item = String> {
    missing
        .into_iter()
        .map(|m| format!("  not there yet, made by another command first: {m}"))
}

fn check(path: &Path) -> crate::Result<()> {
    let origin = path.display().to_string();
    match spec_kind(path)? {
        SpecKind::Dataset => {
            let spec = crate::DatasetSpec::from_file(path)?;
            let sources: Vec<String> = spec.sources.iter().map(|s| s.describe()).collect();
            let mut lines = vec![
                format!("ok: {origin}"),
                format!(
                    "  dataset spec: env {}, {}",
                    spec.env.label(),
                    sources.join(", ")
                ),
            ];
            lines.extend(needs_first(spec.missing_inputs()));
            return print_lines(lines);
        }
        SpecKind::Pretrain => {
            let spec = crate::encoders::pretrain::PretrainSpec::from_file(path)?;
            let missing = needs_first(spec.missing_inputs());
            return print_lines(
                [
                    format!("ok: {origin}"),
                    format!(
                        "  pretraining spec: model `{}` ({}), delays 1..{}, output folder name {}",
                        spec.model.0.typetag_name(),
                        spec.model.0.label(),
                        spec.max_delay,
                        spec.name()
                    ),
                    format!("resolved spec:\n{}", spec.to_toml()?),
                ]
                .into_iter()
                .chain(missing),
            );
        }
        SpecKind::Run => {}
    }
    let spec = RunSpec::from_file(path)?;
    let missing = spec
        .encoder
        .missing_artifacts(&crate::ArtifactStore::from_env())
        .map_err(|e| e.with_origin(&origin))?;
    if !missing.is_empty() {
        // Building the encoder needs stages a run builds first (minutes); say so instead.
        return print_lines([
            format!("ok: {origin}"),
            format!("  run name: {}", spec.run_name()),
            format!(
                "  encoder: {} (not there yet: {})",
                spec.encoder.label(),
                missing.join(", ")
            ),
            format!("resolved spec:\n{}", spec.to_toml()?),
        ]);
    }
    let mut parts = spec.build().map_err(|e| e.with_origin(&origin))?;
    // One reset runs the initial fill, as a run would.
    parts
        .env
        .reset(Some(0))
        .map_err(|e| e.with_origin(&origin))?;
    print_lines([
        format!("ok: {origin}"),
        format!("  run name: {}", spec.run_name()),
        format!(
            "  env: {} (observation {}, action {})",
            spec.env.label(),
            parts.env.observation_space().dim(),
            parts.env.action_space().dim()
        ),
        format!(
            "  delay: {} (max delay {}, fill {})",
            spec.delay.model.label(),
            parts.env.max_delay(),
            format!("{:?}", spec.delay.fill).to_lowercase()
        ),
        format!(
            "  encoder: {} (dim {})",
            spec.encoder.label(),
            parts.encoder.dim()
        ),
        format!("  agent: {}", spec.agent.label()),
        format!("resolved spec:\n{}", spec.to_toml()?),
    ])
}
