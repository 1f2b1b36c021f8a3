//! `grasp-testbed`: command-line glue over the library (`cli/`, one file per subcommand) and the
//! rerun recording of runs (`logging/`, feature `rerun`). Parses, runs, prints the error chain once.

use std::process::ExitCode;

use clap::Parser;

mod cli;
#[cfg(feature = "rerun")]
mod logging;
#[cfg(not(feature = "rerun"))]
#[path = "logging/disabled.rs"]
mod logging;

fn main() -> ExitCode {
    // The program spreads trials and training half-batches over the cores itself. candle's
    // own pool for elementwise ops, shared by every caller behind one lock, would serialise
    // them and spin (training 1.6× slower, measured), and would put a second core under a
    // one-core benchmark.
    if std::env::var_os("CANDLE_NUM_THREADS").is_none() {
        // SAFETY: no other thread exists yet to read the environment.
        unsafe { std::env::set_var("CANDLE_NUM_THREADS", "1") };
    }
    keep_freed_memory();
    let cli = cli::Cli::parse();
    match cli::run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            // Bad arguments exit 2, as clap's own errors do; anything else 1.
            ExitCode::from(if e.downcast_ref::<cli::UsageError>().is_some() { 2 } else { 1 })
        }
    }
}

/// glibc's malloc hands freed memory above its trim threshold back to the system, so every
/// network pass page-faulted its tensors in afresh: a third of `bench segment`'s time in a
/// profile, 28.5 ms per frame with glibc's defaults against 16.0 ms with these settings
/// (README, "From RGB to pose"). A 32 MB mmap
/// threshold (glibc's largest) and a 1 GB trim threshold keep the memory for reuse. Settings a
/// user gives in `GLIBC_TUNABLES` win.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn keep_freed_memory() {
    let user_set = std::env::var("GLIBC_TUNABLES").is_ok_and(|t| t.contains("glibc.malloc."));
    if !user_set {
        // SAFETY: mallopt only sets the allocator's parameters; no other thread runs yet.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
            libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 30);
        }
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn keep_freed_memory() {}
