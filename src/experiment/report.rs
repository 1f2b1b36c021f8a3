//! Pose accuracy against grasp outcome, from a results folder: success per object, success
//! binned by ADD-S / diameter, a logistic regression of success on ADD-S / diameter, and the
//! failure reasons. Written as `report.json` and plotted as `report.png`.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::results::{Manifest, RunError, load_dir, write_atomic};
use super::run::{ObjectRate, summarize};
use super::trial::TrialRecord;
use crate::metrics::logistic::{LogisticFit, fit_logistic};
use crate::metrics::summary::{Z_95, wilson_interval};

/// Upper edges of the ADD-S / diameter bins (the last bin is open).
pub const BIN_EDGES: [f64; 7] = [0.02, 0.05, 0.10, 0.15, 0.20, 0.30, 0.50];

/// Success within one ADD-S / diameter bin.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bin {
    /// Lower edge (inclusive).
    pub lo: f64,
    /// Upper edge (exclusive; `null`: open).
    pub hi: Option<f64>,
    /// Trials in the bin.
    pub trials: usize,
    /// Successes.
    pub successes: usize,
    /// Success rate (`null` when empty).
    pub rate: Option<f64>,
    /// 95 % Wilson interval.
    pub ci95: [f64; 2],
}

/// The report of one results folder.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Scenario name.
    pub scenario: String,
    /// `--set` overrides of the run.
    pub overrides: Vec<String>,
    /// Trials finished.
    pub trials: usize,
    /// Trials in the run.
    pub planned_trials: usize,
    /// Successes.
    pub successes: usize,
    /// Overall success rate.
    pub rate: f64,
    /// Its 95 % Wilson interval.
    pub ci95: [f64; 2],
    /// Per object.
    pub objects: BTreeMap<String, ObjectRate>,
    /// Failure reasons over all objects.
    pub reasons: BTreeMap<String, usize>,
    /// Success by ADD-S / diameter (trials with a pose).
    pub bins: Vec<Bin>,
    /// Trials without a pose (perception failed).
    pub without_pose: usize,
    /// Logistic regression of success on ADD-S / diameter (`null` when it cannot be fitted).
    pub logistic: Option<LogisticFit>,
    /// Why there is no fit, or a caveat about it.
    pub logistic_note: Option<String>,
    /// Mean ADD-S / diameter over trials with a pose.
    pub mean_adds_over_diameter: Option<f64>,
    /// Per object, the share of trials that survived each protocol stage (stages in protocol
    /// order; a trial counts for a stage if it passed it).
    #[serde(default)]
    pub stages: BTreeMap<String, Vec<StageRate>>,
}

/// Success through one protocol stage.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StageRate {
    /// Stage name (`lift`, `hold`, `transport`, …).
    pub stage: String,
    /// Trials that passed it.
    pub passed: usize,
    /// Trials of the object.
    pub trials: usize,
    /// passed / trials.
    pub rate: f64,
    /// Its 95 % Wilson interval.
    pub ci95: [f64; 2],
}

/// Per object, success through each stage any trial reached, in protocol order.
fn stage_rates(records: &[TrialRecord]) -> BTreeMap<String, Vec<StageRate>> {
    use crate::grasp::protocol::Stage;
    use crate::names::Named;
    let reached =
        |r: &TrialRecord, s: &str| r.stages_passed.iter().any(|p| p == s) || r.failed_in.as_deref() == Some(s);
    let stages: Vec<&str> =
        Stage::ALL.iter().map(|s| s.name()).filter(|s| records.iter().any(|r| reached(r, s))).collect();
    let mut out = BTreeMap::new();
    for name in records.iter().map(|r| r.object.as_str()).collect::<std::collections::BTreeSet<_>>() {
        let mine: Vec<&TrialRecord> = records.iter().filter(|r| r.object == name).collect();
        let rates = stages
            .iter()
            .map(|&stage| {
                let passed = mine.iter().filter(|r| r.stages_passed.iter().any(|p| p == stage)).count();
                let (lo, hi) = wilson_interval(passed, mine.len(), Z_95);
                StageRate {
                    stage: stage.to_string(),
                    passed,
                    trials: mine.len(),
                    rate: passed as f64 / mine.len().max(1) as f64,
                    ci95: [lo, hi],
                }
            })
            .collect();
        out.insert(name.to_string(), rates);
    }
    out
}

/// Builds the report of `records` (of the run `manifest` describes).
pub fn build_report(manifest: &Manifest, records: &[TrialRecord]) -> Report {
    let summary = summarize(records);
    let successes = records.iter().filter(|r| r.success).count();
    let (lo, hi) = wilson_interval(successes, records.len(), Z_95);
    let mut reasons = BTreeMap::new();
    for r in records.iter().filter(|r| !r.success) {
        *reasons.entry(r.reason.clone().unwrap_or_else(|| "unknown".into())).or_insert(0) += 1;
    }
    let posed: Vec<(f64, bool)> = records.iter().filter_map(|r| r.adds_over_diameter.map(|a| (a, r.success))).collect();
    let mut bins = Vec::new();
    let mut lower = 0.0;
    for k in 0..=BIN_EDGES.len() {
        let upper = BIN_EDGES.get(k).copied();
        let inside: Vec<bool> =
            posed.iter().filter(|(a, _)| *a >= lower && upper.is_none_or(|u| *a < u)).map(|&(_, s)| s).collect();
        let s = inside.iter().filter(|&&s| s).count();
        let (l, h) = wilson_interval(s, inside.len(), Z_95);
        bins.push(Bin {
            lo: lower,
            hi: upper,
            trials: inside.len(),
            successes: s,
            rate: (!inside.is_empty()).then(|| s as f64 / inside.len() as f64),
            ci95: [l, h],
        });
        lower = upper.unwrap_or(f64::INFINITY);
    }
    let xs: Vec<f64> = posed.iter().map(|p| p.0).collect();
    let ys: Vec<bool> = posed.iter().map(|p| p.1).collect();
    let logistic = fit_logistic(&xs, &ys);
    let logistic_note = if posed.len() < 3 {
        Some("fewer than 3 trials with a pose".into())
    } else if logistic.is_none() {
        Some("no fit: ADD-S / diameter does not vary, or the fit did not converge".into())
    } else if ys.iter().all(|&y| y) || ys.iter().all(|&y| !y) {
        Some("every trial had the same outcome: the slope is Firth's finite estimate, not evidence of an effect".into())
    } else {
        None
    };
    Report {
        scenario: manifest.scenario.clone(),
        overrides: manifest.overrides.clone(),
        trials: records.len(),
        planned_trials: manifest.total_trials(),
        successes,
        rate: successes as f64 / records.len().max(1) as f64,
        ci95: [lo, hi],
        objects: summary.objects,
        reasons,
        bins,
        without_pose: records.len() - posed.len(),
        logistic,
        logistic_note,
        mean_adds_over_diameter: (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64),
        stages: stage_rates(records),
    }
}

/// File name of the report.
pub const REPORT_JSON: &str = "report.json";
/// File name of the report's plot.
pub const REPORT_PNG: &str = "report.png";

/// Reads a results folder, reports on it and writes `report.json` and (with the `plot`
/// feature) `report.png` there; the
/// notice of a dropped partial line comes back too.
pub fn report_dir(dir: &Path) -> Result<(Report, Option<String>), RunError> {
    let (manifest, records, dropped) = load_dir(dir)?;
    if records.is_empty() {
        return Err(RunError::NothingToReport { dir: dir.to_path_buf() });
    }
    Ok((write_report(dir, &manifest, &records)?, dropped))
}

/// Builds the report of `records` and writes it into `dir` as JSON and PNG.
pub fn write_report(dir: &Path, manifest: &Manifest, records: &[TrialRecord]) -> Result<Report, RunError> {
    let report = build_report(manifest, records);
    let json = serde_json::to_string_pretty(&report)
        .map_err(|e| RunError::Io { path: dir.join(REPORT_JSON), message: e.to_string() })?;
    write_atomic(&dir.join(REPORT_JSON), json.as_bytes())?;
    #[cfg(feature = "plot")]
    plot_report(&report, records, &dir.join(REPORT_PNG))
        .map_err(|e| RunError::Io { path: dir.join(REPORT_PNG), message: e.to_string() })?;
    Ok(report)
}

/// The report as text.
pub fn format_report(r: &Report) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let pct = |v: f64| format!("{:.1}%", v * 100.0);
    let _ = writeln!(
        s,
        "scenario {}{}: {} of {} trials, success {} (95 % CI {}–{})",
        r.scenario,
        if r.overrides.is_empty() { String::new() } else { format!(" [{}]", r.overrides.join(" ")) },
        r.trials,
        r.planned_trials,
        pct(r.rate),
        pct(r.ci95[0]),
        pct(r.ci95[1])
    );
    let _ =
        writeln!(s, "\n{:<10} {:>6} {:>8} {:>15} {:>9}  failures", "object", "trials", "success", "95 % CI", "ADD-S/D");
    for (name, o) in &r.objects {
        let reasons = o.reasons.iter().map(|(k, v)| format!("{k} {v}")).collect::<Vec<_>>().join(", ");
        let _ = writeln!(
            s,
            "{:<10} {:>6} {:>8} {:>6.1}–{:>6.1}% {:>9}  {}",
            name,
            o.trials,
            pct(o.rate),
            o.ci95[0] * 100.0,
            o.ci95[1] * 100.0,
            o.mean_adds_over_diameter.map_or("-".into(), pct),
            reasons
        );
    }
    if let Some(first) = r.stages.values().next().filter(|v| !v.is_empty()) {
        let names: Vec<&str> = first.iter().map(|st| st.stage.as_str()).collect();
        let _ = writeln!(s, "\nsuccess through each stage:");
        let _ = writeln!(s, "{:<10} {}", "object", names.iter().map(|n| format!("{n:>12}")).collect::<String>());
        for (name, rates) in &r.stages {
            let cells: String = rates.iter().map(|st| format!("{:>12}", pct(st.rate))).collect();
            let _ = writeln!(s, "{name:<10} {cells}");
        }
    }
    let _ = writeln!(s, "\nsuccess by ADD-S / diameter:");
    for b in &r.bins {
        let range = match b.hi {
            Some(h) => format!("[{:>4.1}, {:>4.1})%", b.lo * 100.0, h * 100.0),
            None => format!("≥ {:.1}%     ", b.lo * 100.0),
        };
        let rate = b.rate.map_or("      -".into(), |v| format!("{:>6.1}%", v * 100.0));
        let _ = writeln!(
            s,
            "  {range} {:>5} trials  {rate}  (95 % CI {:.0}–{:.0}%)",
            b.trials,
            b.ci95[0] * 100.0,
            b.ci95[1] * 100.0
        );
    }
    if r.without_pose > 0 {
        let _ = writeln!(s, "  no pose          {:>5} trials", r.without_pose);
    }
    match &r.logistic {
        Some(f) => {
            let _ = writeln!(
                s,
                "\nlogistic fit (Firth), P(success) = σ(β₀ + β₁·ADD-S/D), n = {}:\n  β₀ = {:.3} ± {:.3}, β₁ = {:.3} ± {:.3}",
                f.n, f.intercept, f.intercept_se, f.slope, f.slope_se
            );
            match (f.x50, f.x50_se) {
                (Some(x), Some(se)) => {
                    let _ = writeln!(s, "  success drops to 50 % at ADD-S/D = {:.1}% ± {:.1}%", x * 100.0, se * 100.0);
                }
                _ => {
                    let _ = writeln!(s, "  no 50 % point (zero slope)");
                }
            }
        }
        None => {
            let _ = writeln!(s, "\nlogistic fit: none");
        }
    }
    if let Some(n) = &r.logistic_note {
        let _ = writeln!(s, "  note: {n}");
    }
    let _ = writeln!(s, "\nfailure reasons:");
    if r.reasons.is_empty() {
        let _ = writeln!(s, "  none");
    }
    for (k, v) in &r.reasons {
        let _ = writeln!(s, "  {k:<26} {v}");
    }
    s
}

/// The plot could not be drawn or written.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct PlotError(pub String);

/// Registers the plots' font once (plotters has none of its own without a system font).
#[cfg(feature = "plot")]
pub(crate) fn register_plot_font() {
    static FONT: std::sync::Once = std::sync::Once::new();
    FONT.call_once(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            plotters::style::FontStyle::Normal,
            epaint_default_fonts::UBUNTU_LIGHT,
        );
    });
}

/// Plots success against ADD-S / diameter as a PNG: per-trial outcomes, binned rates with
/// their 95 % intervals and the logistic fit.
#[cfg(feature = "plot")]
pub fn plot_report(report: &Report, records: &[TrialRecord], path: &Path) -> Result<(), PlotError> {
    use plotters::prelude::*;
    register_plot_font();
    let posed: Vec<(f64, bool)> = records.iter().filter_map(|r| r.adds_over_diameter.map(|a| (a, r.success))).collect();
    let x_max = posed.iter().map(|p| p.0).fold(0.1f64, f64::max).min(1.0) * 1.05 * 100.0;
    let root = BitMapBackend::new(path, (960, 600)).into_drawing_area();
    let e = |e: &dyn std::fmt::Display| PlotError(format!("{}: cannot draw the plot: {e}", path.display()));
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let title = format!("{}: grasp success vs pose error ({} trials)", report.scenario, report.trials);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 24))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..x_max, -0.05..1.05)
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc("ADD-S / object diameter (%)")
        .y_desc("P(success)")
        .label_style(("sans-serif", 16))
        .draw()
        .map_err(|x| e(&x))?;
    // Outcomes, spread vertically by a deterministic jitter so that piles stay visible.
    let jitter = |i: usize| ((i as f64 * 0.618_034) % 1.0 - 0.5) * 0.04;
    chart
        .draw_series(posed.iter().enumerate().map(|(i, &(a, s))| {
            let y = if s { 1.0 } else { 0.0 } + jitter(i);
            Circle::new((a * 100.0, y), 3, if s { GREEN.mix(0.5).filled() } else { RED.mix(0.5).filled() })
        }))
        .map_err(|x| e(&x))?
        .label("trials (success = 1)")
        .legend(|(x, y)| Circle::new((x, y), 3, GREEN.filled()));
    if let Some(fit) = &report.logistic {
        let curve: Vec<(f64, f64)> = (0..=200)
            .map(|k| {
                let x = x_max * k as f64 / 200.0;
                (x, fit.probability(x / 100.0))
            })
            .collect();
        chart
            .draw_series(LineSeries::new(curve, BLUE.stroke_width(2)))
            .map_err(|x| e(&x))?
            .label("logistic fit (Firth)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
    }
    for (k, b) in report.bins.iter().filter(|b| b.trials > 0).enumerate() {
        let hi = b.hi.unwrap_or(x_max / 100.0).min(x_max / 100.0);
        let centre = (b.lo + hi) / 2.0 * 100.0;
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(centre, b.ci95[0]), (centre, b.ci95[1])],
                BLACK.stroke_width(2),
            )))
            .map_err(|x| e(&x))?;
        let bar = chart
            .draw_series(std::iter::once(Rectangle::new(
                [(b.lo * 100.0, b.rate.unwrap_or(0.0) - 0.004), (hi * 100.0, b.rate.unwrap_or(0.0) + 0.004)],
                BLACK.filled(),
            )))
            .map_err(|x| e(&x))?;
        if k == 0 {
            bar.label("success per ADD-S bin, 95 % CI")
                .legend(|(x, y)| Rectangle::new([(x, y - 1), (x + 20, y + 1)], BLACK.filled()));
        }
    }
    chart
        .configure_series_labels()
        .label_font(("sans-serif", 16))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|x| e(&x))?;
    root.present().map_err(|x| e(&x))?;
    Ok(())
}
