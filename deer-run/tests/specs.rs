//! Spec parsing: registry, "did you mean", field errors with positions, round trips.

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use deer_core::registry::{self, PluginKind};
use deer_core::spec;
use deer_run::RunSpec;

fn parse_err(text: &str) -> String {
    let err = RunSpec::from_toml_str(text, "run.toml").unwrap_err();
    assert!(err.is_usage(), "{err}");
    err.to_string()
}

#[test]
fn core_plugins_are_registered_under_their_names() {
    assert_eq!(
        registry::names(PluginKind::Delay),
        vec!["constant", "random_dropping"]
    );
    assert_eq!(registry::names(PluginKind::Encoder), vec!["identity"]);
    assert_eq!(registry::names(PluginKind::Agent), vec!["random"]);
    assert_eq!(registry::names(PluginKind::Env), vec!["index"]);
    spec::check_registry().unwrap();
}

#[test]
fn unknown_plugins_get_did_you_mean_and_the_line() {
    let msg = parse_err("[env]\ntype = \"index\"\n\n[delay]\ntype = \"random_droping\"\n");
    assert_eq!(
        msg,
        "run.toml:5: in [delay]: unknown delay `random_droping`; did you mean \
         `random_dropping`? known: constant, random_dropping"
    );
    let msg = parse_err("[env]\ntype = \"index\"\n[agent]\ntype = \"sca\"\n");
    assert!(msg.contains("unknown agent `sca`; known: random"), "{msg}");
    let msg = parse_err("[env]\nmax_episode_steps = 3\n");
    assert!(msg.contains("[env] needs a `type`, one of: index"), "{msg}");
    let msg = parse_err("[delay]\ntype = \"constant\"\ndelay = 1\n");
    assert!(msg.contains("missing field `env`"), "{msg}");
}

#[test]
fn wrong_fields_name_the_field_and_line() {
    let msg = parse_err(
        "[env]\ntype = \"index\"\n[delay]\ntype = \"random_dropping\"\nd_i = 1\nd_m = 1\nmu = \"high\"\n",
    );
    assert!(
        msg.starts_with("run.toml:7: in [delay]: invalid type: string \"high\", expected f64"),
        "{msg}"
    );
    let msg = parse_err("[env]\ntype = \"index\"\n[eval]\nepisodes = 0\n");
    assert!(
        msg.contains("[eval] episodes = 0 must be between 1 and"),
        "{msg}"
    );
    let msg = parse_err("[env]\ntype = \"index\"\n[train\n");
    assert!(msg.starts_with("run.toml: invalid TOML"), "{msg}");
}

#[test]
fn defaults_fill_everything_but_the_env() {
    let spec = RunSpec::from_toml_str("[env]\ntype = \"index\"\n", "run.toml").unwrap();
    assert_eq!(spec.run_name(), "index__random__const0__s0");
    // A field added later with its default is not written, so that the resolved spec (and
    // the artifact key hashed from it) of an older spec stays the same.
    assert!(!spec.to_toml().unwrap().contains("allow_non_finite"));
    assert_eq!(spec.train.total_steps, 10_000);
    let text = spec.to_toml().unwrap();
    assert!(
        text.contains("[delay]\nfill = \"random\"\ntype = \"constant\"\ndelay = 0"),
        "{text}"
    );
}

#[test]
fn plain_tables_must_be_tables_and_unknown_tables_read_well() {
    let msg = parse_err("eval = [1]\n[env]\ntype = \"index\"\n");
    assert_eq!(
        msg,
        "run.toml: `eval` must be a table ([eval] with its fields), found an array"
    );
    let msg = parse_err("env = 3\n");
    assert!(
        msg.ends_with("must be a table with a `type` (an env plugin), found an integer"),
        "{msg}"
    );
    let msg = parse_err("[env]\ntype = \"index\"\n[trian]\ntotal_steps = 3\n");
    assert!(
        msg.starts_with("run.toml:3: unknown field `trian`"),
        "{msg}"
    );
    assert!(msg.contains("did you mean `train`?"), "{msg}");
    let msg = parse_err(
        "[env]\ntype = \"index\"\n[delay]\ntype = \"constant\"\ndelay = 1\nfil = \"zeros\"\n",
    );
    assert!(
        msg.contains("or `fill` (any delay); did you mean `fill`?"),
        "{msg}"
    );
}

#[test]
fn run_names_are_safe_folder_names() {
    let text = "[env]\ntype = \"index\"\n[delay]\ntype = \"random_dropping\"\nd_i = 1\nd_m = 1\nmu = 1e-320\n";
    let spec = RunSpec::from_toml_str(text, "run.toml").unwrap();
    assert_eq!(spec.run_name(), "index__random__rd1-1-1e-320__s0");
}

#[test]
fn a_name_replaces_agent_and_encoder_in_the_run_name_and_must_be_safe() {
    let base = "[env]\ntype = \"index\"\n[agent]\ntype = \"random\"\n";
    let spec = RunSpec::from_toml_str(&format!("name = \"sacas-given-data\"\n{base}"), "run.toml")
        .unwrap();
    assert_eq!(spec.run_name(), "index__sacas-given-data__const0__s0");
    // Written back with the resolved spec; absent, it is not written (older specs resolve as
    // they did).
    assert!(
        spec.to_toml()
            .unwrap()
            .contains("name = \"sacas-given-data\"")
    );
    let plain = RunSpec::from_toml_str(base, "run.toml").unwrap();
    assert!(!plain.to_toml().unwrap().contains("name"));
    for bad in ["", "a/b", "two words", "a__b", &"x".repeat(61)] {
        let msg = parse_err(&format!("name = {bad:?}\n{base}"));
        assert!(
            msg.contains("`name`") && msg.contains("run's folder name"),
            "{bad:?}: {msg}"
        );
    }
}
