//! `deer list`: the registered plugins.

use std::process::ExitCode;

use crate::registry::{self, PluginKind};
use deer_run::output::print_lines;

/// List the registered plugins by kind, with a line of doc each.
#[derive(Debug, clap::Args)]
pub struct ListArgs {}

impl ListArgs {
    /// Prints the plugins, kind by kind.
    pub fn execute(self) -> crate::Result<ExitCode> {
        let mut lines = Vec::new();
        for kind in PluginKind::ALL {
            lines.push(format!("{kind}:"));
            for plugin in registry::plugins().into_iter().filter(|p| p.kind == kind) {
                lines.push(format!("  {:<18} {}", plugin.name, plugin.doc));
            }
        }
        print_lines(lines).map(|()| ExitCode::SUCCESS)
    }
}
