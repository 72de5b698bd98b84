//! `moa-console`: the operator console. Subcommands are in `cli/`.

mod cli;

fn main() -> std::process::ExitCode {
    moa_console::llm::set_thread_defaults();
    cli::main()
}
