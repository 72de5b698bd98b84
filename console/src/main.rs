//! `moa-console`: the operator console. Subcommands are in `cli/`.

mod cli;

// mimalloc, not glibc's malloc: it keeps freed pages for reuse instead of
// handing them back and faulting them in again, which was most of a large
// tree's load (flat 10,000 leaves: 5.3 ms under glibc, 2.2 ms; docs/benchmarks.md).
#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> std::process::ExitCode {
    moa_console::llm::set_thread_defaults();
    cli::main()
}
