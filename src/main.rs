//! `grasp-testbed`: command-line glue over the library. Parses, runs, prints the error chain once.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = grasp_testbed::cli::Cli::parse();
    match grasp_testbed::cli::run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}
