//! The plugin registry: every plugin's kind, stable name and one line of doc.
//!
//! typetag (de)serializes the specs; this registry is what lets deer list plugins and
//! answer an unknown name with "did you mean". A plugin registers with
//! [`register_plugin!`](crate::register_plugin) next to its `#[typetag::serde(name = ...)]`
//! impl, under the same name; [`crate::spec::check_registry`] verifies the two agree.

use std::fmt;

/// The kinds of plugin a run is made of.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum PluginKind {
    /// An environment ([`crate::spec::EnvSpec`]).
    Env,
    /// A delay model ([`crate::spec::DelaySpec`]).
    Delay,
    /// An encoder of information states ([`crate::spec::EncoderSpec`]).
    Encoder,
    /// An agent ([`crate::spec::AgentSpec`]).
    Agent,
    /// A seq2seq model of information states, which `deer pretrain` trains and the
    /// seq2seq encoders run (the `[model]` table of a pretraining spec; its trait is
    /// deer-encoders' `Seq2SeqModelSpec`).
    Model,
}

impl PluginKind {
    /// Every kind, in the order of a run's data flow, then the encoders' models.
    pub const ALL: [PluginKind; 5] = [
        Self::Env,
        Self::Delay,
        Self::Encoder,
        Self::Agent,
        Self::Model,
    ];

    /// The kind's name, as in spec tables (`env`, `delay`, `encoder`, `agent`, `model`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Env => "env",
            Self::Delay => "delay",
            Self::Encoder => "encoder",
            Self::Agent => "agent",
            Self::Model => "model",
        }
    }
}

impl fmt::Display for PluginKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One registered plugin.
#[derive(Debug)]
pub struct Plugin {
    /// Its kind.
    pub kind: PluginKind,
    /// Its stable snake_case name: the `type` in spec tables.
    pub name: &'static str,
    /// One line saying what it is and its main fields.
    pub doc: &'static str,
}

inventory::collect!(Plugin);

/// Registers a plugin's name and doc line; use it beside the spec's
/// `#[typetag::serde(name = "...")]` impl, with the same name.
///
/// ```
/// use deer_core::registry::{self, PluginKind};
///
/// deer_core::register_plugin!(Delay, "my_delay", "an example delay model");
/// assert!(registry::names(PluginKind::Delay).contains(&"my_delay"));
/// ```
#[macro_export]
macro_rules! register_plugin {
    ($kind:ident, $name:literal, $doc:literal) => {
        $crate::inventory::submit! {
            $crate::registry::Plugin {
                kind: $crate::registry::PluginKind::$kind,
                name: $name,
                doc: $doc,
            }
        }
    };
}

/// Every registered plugin, sorted by kind then name.
pub fn plugins() -> Vec<&'static Plugin> {
    let mut all: Vec<&'static Plugin> = inventory::iter::<Plugin>.into_iter().collect();
    all.sort_by_key(|p| (p.kind, p.name));
    all
}

/// The registered names of one kind, sorted.
pub fn names(kind: PluginKind) -> Vec<&'static str> {
    plugins()
        .into_iter()
        .filter(|p| p.kind == kind)
        .map(|p| p.name)
        .collect()
}

/// The candidate closest to `name`, if one is close enough to be a likely typo: one edit
/// away for a name of two letters or more (a letter wrong, missing or extra, or two
/// neighbours swapped), or similar by
/// Jaro–Winkler (at least 0.8). The edit rule is what short names need: Jaro–Winkler's
/// matching window is too narrow for them (`tua` and `tau` score 0.56).
pub fn suggest<'a>(name: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    candidates
        .into_iter()
        .map(|c| {
            let one_edit = name.chars().count() >= 2 && strsim::osa_distance(name, c) <= 1;
            (one_edit, strsim::jaro_winkler(name, c), c)
        })
        .filter(|&(one_edit, score, _)| one_edit || score >= 0.8)
        .max_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)))
        .map(|(_, _, c)| c)
}

/// `Ok` when `name` is a registered plugin of `kind`, else the message
/// "unknown `kind` `x`; did you mean `y`? known: a, b".
pub fn check_known(kind: PluginKind, name: &str) -> Result<(), String> {
    let known = names(kind);
    if known.contains(&name) {
        return Ok(());
    }
    let hint = suggest(name, known.iter().copied())
        .map(|s| format!("; did you mean `{s}`?"))
        .unwrap_or_else(|| ";".to_string());
    let list = if known.is_empty() {
        "none registered".to_string()
    } else {
        known.join(", ")
    };
    Err(format!("unknown {kind} `{name}`{hint} known: {list}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_names_one_edit_away_get_a_suggestion() {
        let fields = ["hidden", "gamma", "tau", "q_lr", "alpha"];
        assert_eq!(suggest("tua", fields), Some("tau"));
        assert_eq!(suggest("ta", fields), Some("tau"));
        assert_eq!(suggest("q_l", fields), Some("q_lr"));
        assert_eq!(suggest("xyz", fields), None);
        assert_eq!(suggest("x", ["d", "mu"]), None);
    }

    #[test]
    fn unknown_names_get_a_suggestion_and_the_known_list() {
        let err = check_known(PluginKind::Delay, "constnt").unwrap_err();
        assert!(
            err.starts_with("unknown delay `constnt`; did you mean `constant`?"),
            "{err}"
        );
        assert!(err.contains("known: constant, random_dropping"), "{err}");
        let far = check_known(PluginKind::Delay, "zzz").unwrap_err();
        assert!(!far.contains("did you mean"), "{far}");
        assert!(check_known(PluginKind::Agent, "random").is_ok());
    }
}
