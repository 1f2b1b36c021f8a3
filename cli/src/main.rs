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
