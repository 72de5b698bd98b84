//! `moa-console`: the operator console. Subcommands are in `cli/`.

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
