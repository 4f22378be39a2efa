//! The `deer` command line; everything is in [`deer::cli`].

fn main() -> std::process::ExitCode {
    deer::cli::main()
}
