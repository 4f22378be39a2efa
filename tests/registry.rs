//! Every built-in plugin is registered, under its stable name, in both the registry and
//! typetag (registrations can vanish at link time; this is the guard).

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use deer::registry::{self, PluginKind};

/// The built-in envs of this build: the MuJoCo ports and `gymnasium` come with features.
fn builtin_envs() -> Vec<&'static str> {
    let mut envs = vec!["index", "pendulum"];
    if cfg!(feature = "mujoco") {
        envs.extend([
            "ant",
            "half_cheetah",
            "hopper",
            "reacher",
            "swimmer",
            "walker2d",
        ]);
    }
    if cfg!(feature = "python") {
        envs.push("gymnasium");
    }
    envs.sort_unstable();
    envs
}

#[test]
fn every_builtin_plugin_is_registered() {
    let expected = [
        (PluginKind::Env, builtin_envs()),
        (PluginKind::Delay, vec!["constant", "random_dropping"]),
        (
            PluginKind::Encoder,
            vec![
                "augmented",
                "gru_seq2seq",
                "identity",
                "online_seq2seq",
                "predicted_state",
                "pretrained_seq2seq",
            ],
        ),
        (
            PluginKind::Agent,
            vec!["dats", "dcac", "iql", "pex", "random", "sac"],
        ),
        (PluginKind::Model, vec!["gru", "lstm_seq2seq", "mlp_padded"]),
    ];
    for (kind, names) in expected {
        assert_eq!(registry::names(kind), names, "{kind} plugins");
    }
    deer::spec::check_registry().unwrap();
    deer::encoders::seq2seq_model::check_registry().unwrap();
    assert!(registry::plugins().iter().all(|p| !p.doc.is_empty()));
}
