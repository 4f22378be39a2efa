//! `deer plugin new NAME --agent|--encoder|--delay|--env|--model`: a plugin crate that
//! builds and passes its tests as generated, against this deer checkout (or `--deer PATH`).
//!
//! The crate: `Cargo.toml` (deer and deer-build by path, deer's dev profiles so that deer's
//! target folder, which `.cargo/config.toml` names, reuses deer's builds; without deer's
//! default features, MuJoCo and Python, with `--no-default-features`), `build.rs`,
//! `.cargo/config.toml` with the checkout's paths, a copy of deer's `Cargo.lock`, a skeleton
//! of the chosen kind with its registration (`src/lib.rs`), a test that checks the registry
//! and trains a few steps (a model's pretrains it first and encodes with it), and a `deer`
//! binary with the plugin linked in. It is written in a hidden folder beside the
//! target and renamed when complete, so a failure leaves nothing half-made.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use crate::registry::{self, PluginKind};
use crate::{Error, Result};
use deer_run::output::print_lines;

/// Make plugin crates.
#[derive(Debug, clap::Args)]
pub struct PluginArgs {
    #[command(subcommand)]
    command: PluginCommand,
}

#[derive(Debug, clap::Subcommand)]
enum PluginCommand {
    /// Write a new plugin crate that builds and passes its tests as generated.
    New(NewArgs),
}

/// `deer plugin new`'s arguments.
#[derive(Debug, clap::Args)]
#[command(group(
    clap::ArgGroup::new("kind")
        .required(true)
        .args(["agent", "encoder", "delay", "env", "model"])
))]
pub struct NewArgs {
    /// The crate's name and folder, e.g. `my-encoder`; the plugin's `type` is the same in
    /// snake_case (`my_encoder`) unless `--type` names it.
    name: String,
    /// The plugin's `type` in specs (snake_case, e.g. `ddpg`), and so its Rust type's
    /// name (`DdpgAgent`); default: the crate's name in snake_case.
    #[arg(long = "type", value_name = "TYPE")]
    type_name: Option<String>,
    /// An agent (acts, learns from transitions, checkpoints).
    #[arg(long)]
    agent: bool,
    /// An encoder of information states.
    #[arg(long)]
    encoder: bool,
    /// A delay model.
    #[arg(long)]
    delay: bool,
    /// An environment.
    #[arg(long)]
    env: bool,
    /// A seq2seq model of information states (`[model] type`), on the autodiff path.
    #[arg(long)]
    model: bool,
    /// Build against deer without its default features (no MuJoCo, no Python: the
    /// classic-control envs only), as `cargo build --no-default-features` builds deer.
    #[arg(long)]
    no_default_features: bool,
    /// The folder to create the crate's folder in.
    #[arg(long, default_value = ".")]
    dir: PathBuf,
    /// The deer checkout to build against (default: the one this `deer` was built from).
    #[arg(long)]
    deer: Option<PathBuf>,
}

impl PluginArgs {
    /// Runs the subcommand.
    pub fn execute(self) -> Result<ExitCode> {
        match self.command {
            PluginCommand::New(args) => args.execute(),
        }
    }
}

/// The files of a plugin crate, as templates (`{{…}}` placeholders).
mod template {
    pub const CARGO_TOML: &str = include_str!("../../templates/plugin/Cargo.toml.in");
    pub const BUILD_RS: &str = include_str!("../../templates/plugin/build.rs.in");
    pub const CONFIG_TOML: &str = include_str!("../../templates/plugin/config.toml.in");
    pub const BIN_RS: &str = include_str!("../../templates/plugin/bin.rs.in");
    pub const README: &str = include_str!("../../templates/plugin/README.md.in");
    pub const AGENT: &str = include_str!("../../templates/plugin/agent.rs.in");
    pub const AGENT_TEST: &str = include_str!("../../templates/plugin/agent_test.rs.in");
    pub const ENCODER: &str = include_str!("../../templates/plugin/encoder.rs.in");
    pub const DELAY: &str = include_str!("../../templates/plugin/delay.rs.in");
    pub const ENV: &str = include_str!("../../templates/plugin/env.rs.in");
    pub const MODEL: &str = include_str!("../../templates/plugin/model.rs.in");
    pub const KIND_TEST: &str = include_str!("../../templates/plugin/kind_test.rs.in");
}

/// A small SAC, for the tests of plugins that are not agents.
const SMALL_SAC: &str =
    "[agent]\ntype = \"sac\"\nhidden = [16, 16]\nbatch_size = 32\nlearning_starts = 64";

impl NewArgs {
    fn kind(&self) -> PluginKind {
        match (self.agent, self.encoder, self.delay, self.model) {
            (true, ..) => PluginKind::Agent,
            (_, true, ..) => PluginKind::Encoder,
            (_, _, true, _) => PluginKind::Delay,
            (.., true) => PluginKind::Model,
            _ => PluginKind::Env,
        }
    }

    /// Writes the crate and says how to use it.
    pub fn execute(self) -> Result<ExitCode> {
        let kind = self.kind();
        plugin_name(&self.name)?;
        let type_name = plugin_name(self.type_name.as_deref().unwrap_or(&self.name))?;
        if registry::names(kind).contains(&type_name.as_str()) {
            return Err(Error::spec(format!(
                "a {kind} plugin named `{type_name}` is already registered (`deer list`): \
                 pick another name"
            )));
        }
        let deer = deer_checkout(self.deer.as_deref())?;
        let folder = self.dir.join(&self.name);
        if folder.exists() {
            return Err(Error::spec(format!(
                "{} already exists: nothing was written",
                folder.display()
            )));
        }
        let features = if self.no_default_features {
            Features::None
        } else {
            Features::Default
        };
        let files = crate_files(&self.name, &type_name, kind, features, &deer)?;
        write_atomically(&folder, &files)?;
        print_lines([
            format!(
                "wrote the {kind} plugin `{type_name}` in {}:",
                folder.display()
            ),
            format!("  cd {} && cargo test", folder.display()),
            format!("  cargo run --release --bin deer-{} -- list", self.name),
        ])
        .map(|()| ExitCode::SUCCESS)
    }
}

/// Names a plugin crate cannot take: Rust's keywords (the crate's name is a path in
/// `use NAME as _`) and the crates it depends on.
const RESERVED: &[&str] = &[
    "abstract",
    "alloc",
    "as",
    "async",
    "await",
    "become",
    "box",
    "break",
    "const",
    "continue",
    "core",
    "crate",
    "deer",
    "deer_algos",
    "deer_build",
    "deer_core",
    "deer_encoders",
    "deer_envs",
    "deer_nn",
    "deer_run",
    "do",
    "dyn",
    "else",
    "enum",
    "extern",
    "false",
    "final",
    "fn",
    "for",
    "gen",
    "if",
    "impl",
    "in",
    "let",
    "loop",
    "macro",
    "match",
    "mod",
    "move",
    "mut",
    "override",
    "priv",
    "proc_macro",
    "pub",
    "rand",
    "ref",
    "return",
    "self",
    "serde",
    "serde_json",
    "static",
    "std",
    "struct",
    "super",
    "tempfile",
    "test",
    "trait",
    "true",
    "try",
    "type",
    "typeof",
    "typetag",
    "unsafe",
    "unsized",
    "use",
    "virtual",
    "where",
    "while",
    "yield",
];

/// The plugin's `type` for a crate named `name`: `name` in snake_case, which must be a
/// lowercase identifier (letters, digits, `-` or `_`, starting with a letter) that is not
/// [`RESERVED`].
fn plugin_name(name: &str) -> Result<String> {
    let ok = name.len() <= 64
        && name.starts_with(|c: char| c.is_ascii_lowercase())
        && name
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-' || c == '_')
        && !name.ends_with(['-', '_']);
    let snake = name.replace('-', "_");
    if ok && RESERVED.contains(&snake.as_str()) {
        return Err(Error::spec(format!(
            "plugin name {name:?} is a Rust keyword or the name of a crate the plugin depends \
             on: pick another"
        )));
    }
    if ok {
        Ok(snake)
    } else {
        Err(Error::spec(format!(
            "plugin name {name:?}: use 1 to 64 lowercase letters, digits, `-` or `_`, \
             starting with a letter (e.g. `my-encoder`)"
        )))
    }
}

/// The types the skeletons import: a generated type (`{{Name}}`, `{{Name}}Spec`,
/// `{{Name}}Net`) must not take one of these names.
const IMPORTED_TYPES: &[&str] = &[
    "AgentContext",
    "AgentSpec",
    "ArtifactStore",
    "AutodiffModel",
    "AutodiffSeq2Seq",
    "BatchTensors",
    "BoxSpace",
    "DelayEvent",
    "DelayModel",
    "DelaySpec",
    "EncoderContext",
    "EncoderSpec",
    "EnvSpec",
    "InfoState",
    "ModelShape",
    "PluginKind",
    "ReplayBuffer",
    "RunSpec",
    "SeededRng",
    "Seq2SeqBatch",
    "Seq2SeqModel",
    "Seq2SeqModelSpec",
    "TimeLimit",
    "TrainOptions",
];

/// The Rust name of the plugin's type: `snake` in CamelCase, with the kind's word after
/// it unless it already ends so (`my_encoder` → `MyEncoder`, `smooth` → `SmoothEncoder`,
/// `encoder` → `EncoderEncoder`), so it never takes the name of a trait the skeleton
/// imports (`Encoder`, `EncoderSpec`, ...); a name that would still meet an imported type
/// (`autodiff` → `AutodiffModel`) gets `Plugin` before the kind's word.
fn type_name_for(snake: &str, kind_word: &str) -> String {
    let camel = camel_case(snake);
    let name = if camel.len() > kind_word.len() && camel.ends_with(kind_word) {
        camel.clone()
    } else {
        camel.clone() + kind_word
    };
    let taken = ["", "Spec", "Net"]
        .iter()
        .any(|suffix| IMPORTED_TYPES.contains(&format!("{name}{suffix}").as_str()));
    if taken {
        format!("{camel}Plugin{kind_word}")
    } else {
        name
    }
}

/// `my_encoder` → `MyEncoder`.
fn camel_case(snake: &str) -> String {
    snake
        .split('_')
        .map(|part| {
            let mut chars = part.chars();
            chars.next().map_or_else(String::new, |first| {
                first.to_ascii_uppercase().to_string() + chars.as_str()
            })
        })
        .collect()
}

/// The deer checkout: `given`, or the one this binary was built from; it must hold deer's
/// manifest, lock file and set-up scripts.
fn deer_checkout(given: Option<&Path>) -> Result<PathBuf> {
    let dir = given.unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")));
    // Absolute but not resolved: the paths stay the ones deer's own `.cargo/config.toml`
    // gives its build scripts, so both workspaces' builds agree.
    let dir = std::path::absolute(dir).map_err(|e| {
        Error::spec(format!(
            "the deer checkout {}: {e} (pass --deer PATH)",
            dir.display()
        ))
    })?;
    for needed in [
        "Cargo.toml",
        "Cargo.lock",
        "scripts/pkg-config-deer",
        "deer-build",
    ] {
        if !dir.join(needed).exists() {
            return Err(Error::spec(format!(
                "{} is not a deer checkout (no {needed}); pass --deer PATH",
                dir.display()
            )));
        }
    }
    let path = dir.to_str().ok_or_else(|| {
        Error::spec(format!(
            "the deer checkout's path {} is not UTF-8, which Cargo.toml cannot hold",
            dir.display()
        ))
    })?;
    if path
        .chars()
        .any(|c| c == '"' || c == '\\' || c.is_control())
    {
        return Err(Error::spec(format!(
            "the deer checkout's path {path:?} holds a quote, a backslash or a control \
             character, which the generated TOML files cannot hold as written"
        )));
    }
    Ok(dir)
}

/// deer's `[profile]` tables, with deer's own crates given each profile's own settings (in
/// the plugin's workspace they are dependencies, which `package."*"` would optimise fully and
/// build without checks) and, over those, deer's tables for one of its crates (deer-nn's
/// `opt-level`), so both workspaces build deer's crates the same way.
fn profiles(deer: &Path) -> Result<String> {
    let path = deer.join("Cargo.toml");
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    let manifest: toml::Table =
        toml::from_str(&text).map_err(|e| Error::Other(format!("{}: {e}", path.display())))?;
    let mut profile = manifest
        .get("profile")
        .and_then(toml::Value::as_table)
        .cloned()
        .unwrap_or_default();
    let crates: Vec<String> = manifest
        .get("workspace")
        .and_then(|w| w.get("dependencies"))
        .and_then(toml::Value::as_table)
        .map(|deps| {
            deps.keys()
                .filter(|k| k.starts_with("deer"))
                .cloned()
                .collect()
        })
        .unwrap_or_default();
    // Each profile's own settings for deer's crates: in deer's workspace they are members,
    // which the profile's `package."*"` does not reach.
    for (_, table) in profile.iter_mut() {
        let Some(table) = table.as_table_mut() else {
            continue;
        };
        let mut own = toml::Table::new();
        for key in ["opt-level", "debug", "debug-assertions", "overflow-checks"] {
            if let Some(v) = table.get(key) {
                own.insert(key.to_string(), v.clone());
            }
        }
        if own.is_empty() {
            continue;
        }
        let packages = table
            .entry("package")
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if let Some(packages) = packages.as_table_mut() {
            for name in &crates {
                let mut settings = own.clone();
                if let Some(deers) = packages.get(name).and_then(toml::Value::as_table) {
                    settings.extend(deers.clone());
                }
                packages.insert(name.clone(), toml::Value::Table(settings));
            }
        }
    }
    let mut root = toml::Table::new();
    root.insert("profile".into(), toml::Value::Table(profile));
    toml::to_string(&root).map_err(|e| Error::Other(e.to_string()))
}

/// Which of deer's features the crate builds against.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Features {
    /// deer's defaults: native MuJoCo envs and Python (gymnasium), linked into the binary.
    Default,
    /// None: the classic-control envs only, no MuJoCo or Python to set up or link.
    None,
}

impl Features {
    /// The `deer` dependency's line in `Cargo.toml`.
    fn dependency(self, deer: &str) -> String {
        match self {
            Features::Default => format!("deer = {{ path = \"{deer}\" }}"),
            Features::None => {
                format!("deer = {{ path = \"{deer}\", default-features = false }}")
            }
        }
    }

    /// `build.rs`'s `mujoco` and `python` flags.
    fn runtime(self) -> &'static str {
        match self {
            Features::Default => "true",
            Features::None => "false",
        }
    }
}

/// Every file of the crate, by path inside it.
fn crate_files(
    crate_name: &str,
    type_name: &str,
    kind: PluginKind,
    features: Features,
    deer: &Path,
) -> Result<Vec<(PathBuf, String)>> {
    let deer_path = deer.to_string_lossy();
    let (source, test, kind_word, kind_enum, spec) = match kind {
        PluginKind::Agent => (template::AGENT, template::AGENT_TEST, "agent", "Agent", ""),
        PluginKind::Encoder => (
            template::ENCODER,
            template::KIND_TEST,
            "encoder",
            "Encoder",
            "[env]\ntype = \"pendulum\"\n[delay]\ntype = \"constant\"\ndelay = 2\n[encoder]\ntype = \"{{name}}\"\n{{sac}}",
        ),
        PluginKind::Delay => (
            template::DELAY,
            template::KIND_TEST,
            "delay",
            "Delay",
            "[env]\ntype = \"pendulum\"\n[delay]\ntype = \"{{name}}\"\n[encoder]\ntype = \"augmented\"\n{{sac}}",
        ),
        PluginKind::Model => (
            template::MODEL,
            template::KIND_TEST,
            "model",
            "Model",
            "[env]\ntype = \"pendulum\"\n[delay]\ntype = \"constant\"\ndelay = 2\n[encoder]\ntype = \"pretrained_seq2seq\"\n[encoder.pretrain]\nmax_delay = 2\n[encoder.pretrain.collect.env]\ntype = \"pendulum\"\n[[encoder.pretrain.collect.sources]]\npolicy = \"random\"\nepisodes = 3\n[encoder.pretrain.model]\ntype = \"{{name}}\"\nhidden = 8\n[encoder.pretrain.train]\nepochs = 2\nbatches_per_epoch = 5\nbatch_size = 16\n{{sac}}",
        ),
        _ => (
            template::ENV,
            template::KIND_TEST,
            "env",
            "Env",
            "[env]\ntype = \"{{name}}\"\n[delay]\ntype = \"constant\"\ndelay = 1\n[encoder]\ntype = \"augmented\"\n{{sac}}",
        ),
    };
    let fill = |text: &str| -> String {
        text.replace("{{spec}}", spec)
            .replace("{{sac}}", SMALL_SAC)
            .replace("{{deer_dependency}}", &features.dependency(&deer_path))
            .replace("{{runtime}}", features.runtime())
            .replace("{{deer}}", &deer_path)
            .replace("{{crate_snake}}", &crate_name.replace('-', "_"))
            .replace("{{crate}}", crate_name)
            .replace("{{name}}", type_name)
            .replace("{{Name}}", &type_name_for(type_name, kind_enum))
            .replace("{{kind}}", kind_word)
            .replace("{{Kind}}", kind_enum)
    };
    let lock_path = deer.join("Cargo.lock");
    let lock = std::fs::read_to_string(&lock_path).map_err(|e| Error::io(&lock_path, e))?;
    let cargo_toml = fill(template::CARGO_TOML).replace("{{profiles}}", &profiles(deer)?);
    Ok(vec![
        ("Cargo.toml".into(), cargo_toml),
        ("Cargo.lock".into(), lock),
        ("build.rs".into(), fill(template::BUILD_RS)),
        (".cargo/config.toml".into(), fill(template::CONFIG_TOML)),
        (".gitignore".into(), "/target\n".into()),
        ("README.md".into(), fill(template::README)),
        ("src/lib.rs".into(), fill(source)),
        (
            PathBuf::from(format!("src/bin/deer-{crate_name}.rs")),
            fill(template::BIN_RS),
        ),
        (PathBuf::from(format!("tests/{type_name}.rs")), fill(test)),
    ])
}

/// Writes `files` in a new hidden folder beside `folder` and renames it to `folder` when
/// all are written; on any failure the hidden folder is removed.
fn write_atomically(folder: &Path, files: &[(PathBuf, String)]) -> Result<()> {
    let parent = folder
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
    let partial = tempfile::Builder::new()
        .prefix(".deer-plugin-new-")
        .tempdir_in(parent)
        .map_err(|e| Error::io(parent, e))?;
    for (path, text) in files {
        let path = partial.path().join(path);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        std::fs::write(&path, text).map_err(|e| Error::io(&path, e))?;
    }
    std::fs::rename(partial.path(), folder).map_err(|e| Error::io(folder, e))?;
    // Renamed away: nothing is left for the guard to remove.
    let _ = partial.keep();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_become_snake_case_types_and_bad_ones_are_refused() {
        assert_eq!(plugin_name("my-encoder").ok(), Some("my_encoder".into()));
        assert_eq!(camel_case("my_encoder2"), "MyEncoder2");
        assert_eq!(type_name_for("my_encoder", "Encoder"), "MyEncoder");
        assert_eq!(type_name_for("encoder", "Encoder"), "EncoderEncoder");
        assert_eq!(type_name_for("state", "Agent"), "StateAgent");
        assert_eq!(type_name_for("autodiff", "Model"), "AutodiffPluginModel");
        assert_eq!(type_name_for("seq2_seq", "Model"), "Seq2SeqPluginModel");
        assert_eq!(
            type_name_for("seq2_seq_model", "Model"),
            "Seq2SeqModelPluginModel"
        );
        for bad in [
            "",
            "My",
            "1x",
            "a b",
            "x-",
            "é",
            &"a".repeat(65),
            "type",
            "deer-core",
            "serde",
        ] {
            assert!(plugin_name(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn a_plugin_workspace_builds_deers_crates_as_deer_does() {
        let text = profiles(Path::new(env!("CARGO_MANIFEST_DIR"))).unwrap();
        let table: toml::Table = toml::from_str(&text).unwrap();
        let dev = &table["profile"]["dev"]["package"];
        // Dependencies: optimised, without checks.
        assert_eq!(dev["*"]["opt-level"].as_integer(), Some(3));
        assert_eq!(dev["*"]["overflow-checks"].as_bool(), Some(false));
        // deer's crates: the dev profile's own settings, checks on ...
        for name in ["deer", "deer-core", "deer-algos"] {
            assert_eq!(dev[name]["opt-level"].as_integer(), Some(1), "{name}");
            assert_eq!(
                dev[name]["debug-assertions"].as_bool(),
                Some(true),
                "{name}"
            );
            assert_eq!(dev[name]["overflow-checks"].as_bool(), Some(true), "{name}");
        }
        // ... and deer's own table for one of them over those.
        assert_eq!(dev["deer-nn"]["opt-level"].as_integer(), Some(3));
        assert_eq!(dev["deer-nn"]["overflow-checks"].as_bool(), Some(true));
    }
}
