//! The `vsn` command line: parses arguments and dispatches to one module per subcommand.

mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    name_rayon_threads();
    bound_malloc_arenas();
    let args = cli::Cli::parse();
    cli::interrupt::install();
    match cli::run(args) {
        Ok(code) => code,
        Err(err) if cli::is_broken_pipe(&err) => ExitCode::SUCCESS,
        Err(err) => {
            // One line: the error and its context chain, joined.
            eprintln!("vsn: error: {err:#}");
            ExitCode::from(cli::failure_status(&err))
        }
    }
}

/// Sets `RAYON_NUM_THREADS`, when unset, to what rayon would take anyway (the available
/// cores). candle asks for its thread count on every matrix product and, without the
/// variable, reads `/proc/cpuinfo` to find it: 26,000 reads in 5 s of a house evaluation, which
/// then spent three quarters of its time in the kernel. Results do not depend on the count
/// (`tests/train.rs` trains with 3 and with the default).
fn name_rayon_threads() {
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        let cores = std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get);
        // SAFETY: the first thing main does, before any other thread exists.
        unsafe { std::env::set_var("RAYON_NUM_THREADS", cores.to_string()) };
    }
}

/// Caps glibc's malloc arenas at the core count (its default allows eight per core). Memory a
/// thread frees is reused by the threads of its own arena only, so commands whose rows are made
/// on one thread and dropped on another grew with the arena count: on a 2-core VM, `vsn export
/// minari` of 30 episodes of 224x224 frames peaked at 289 MB with the default and 232 MB with
/// two arenas, `vsn verify` of them at 199 and 143 MB, `vsn record` at 162 and 133 MB, at the
/// same speed.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn bound_malloc_arenas() {
    let cores = std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get);
    // SAFETY: mallopt sets one of malloc's parameters; main calls this before any other thread
    // exists. It returns 0 where glibc refuses, and the default then stays.
    unsafe { libc::mallopt(libc::M_ARENA_MAX, i32::try_from(cores).unwrap_or(i32::MAX)) };
}

/// Elsewhere the allocator's own arenas stay as they are.
#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn bound_malloc_arenas() {}
