//! Run ten grasp trials and read their records.
//!
//! ```sh
//! cargo run --release --example ten_trials
//! ```
//!
//! Two trials of each of the paper's five objects with the true pose (the oracle), on all
//! cores; the same records come out whatever the thread count. `grasp-testbed run` does the
//! same and writes a results folder; this is the library call underneath.

use std::path::Path;

use grasp_testbed::experiment::Scenario;
use grasp_testbed::experiment::run::{RunOptions, run, summarize};
use grasp_testbed::experiment::trial::PerceptionMode;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scenario = Scenario::load(&repo.join("scenarios/paper.toml"))?;
    let options =
        RunOptions { trials_per_object: Some(2), perception: Some(PerceptionMode::Oracle), ..Default::default() };
    let records = run(&scenario, &repo.join("models"), &options)?;
    for r in &records {
        let outcome = if r.success { "success".to_string() } else { r.reason.clone().unwrap_or_default() };
        let grasp = r.grasp.as_ref().map_or("-", |g| g.name.as_str());
        println!(
            "trial {:2} {:<7} {:<8} grasp {:<22} lifted {:.3} m",
            r.trial, r.object, outcome, grasp, r.height_gain_m
        );
    }
    let summary = summarize(&records);
    println!("mean success {:.0} %", 100.0 * summary.mean_rate);
    Ok(())
}
