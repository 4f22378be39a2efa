//! The `deer` command line with this crate's plugins linked in:
//! `cargo run -p deer-plugin-example --bin deer-example -- list` shows `markov` and
//! `pending_mean` beside the built-ins.

use deer_plugin_example as _; // linking the crate registers its plugins

fn main() -> std::process::ExitCode {
    deer::cli::main()
}
