//! Every built-in plugin is registered, under its stable name, in both the registry and
//! typetag (registrations can vanish at link time; this is the guard).

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use deer::registry::{self, PluginKind};

#[test]
fn every_builtin_plugin_is_registered() {
    let expected = [
        (
            PluginKind::Env,
            vec![
                "ant",
                "gymnasium",
                "half_cheetah",
                "hopper",
                "index",
                "pendulum",
                "reacher",
                "swimmer",
                "walker2d",
            ],
        ),
        (PluginKind::Delay, vec!["constant", "random_dropping"]),
        (PluginKind::Encoder, vec!["augmented", "identity"]),
        (PluginKind::Agent, vec!["random"]),
    ];
    for (kind, names) in expected {
        assert_eq!(registry::names(kind), names, "{kind} plugins");
    }
    deer::spec::check_registry().unwrap();
    assert!(registry::plugins().iter().all(|p| !p.doc.is_empty()));
}
