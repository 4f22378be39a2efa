//! The `deer` command line with the `td3` agent linked in:
//! `cargo run --release -p deer-plugin-td3 --bin deer-td3 -- list` shows it beside the
//! built-ins, and `... -- run configs/pendulum-td3.toml` trains it.

use deer_plugin_td3 as _; // linking the crate registers the plugin

fn main() -> std::process::ExitCode {
    deer::cli::main()
}
