//! The regression gate: two results folders, per-object success and pose-error changes with
//! their intervals, and a verdict. A change is a regression when the 95 % interval of the
//! success-rate difference (Newcombe's hybrid score interval, built from the two Wilson
//! intervals) lies wholly below zero, or when mean ADD-S / diameter grows by more than a margin.

use std::collections::BTreeSet;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::results::{RunError, load_dir};
use super::trial::TrialRecord;
use crate::metrics::summary::{Z_95, wilson_interval};

/// Gate settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CompareOptions {
    /// Largest allowed growth of mean ADD-S / diameter (0.01: one percent of the diameter).
    pub adds_margin: f64,
}

impl Default for CompareOptions {
    fn default() -> Self {
        CompareOptions { adds_margin: 0.01 }
    }
}

/// One side of a comparison, for one object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Side {
    /// Trials.
    pub trials: usize,
    /// Successes.
    pub successes: usize,
    /// Success rate.
    pub rate: f64,
    /// 95 % Wilson interval.
    pub ci95: [f64; 2],
    /// Mean ADD-S / diameter over trials with a pose.
    pub mean_adds_over_diameter: Option<f64>,
}

impl Side {
    fn of<'a>(records: impl Iterator<Item = &'a TrialRecord>) -> Side {
        let (mut n, mut s, mut adds) = (0, 0, Vec::new());
        for r in records {
            n += 1;
            s += r.success as usize;
            adds.extend(r.adds_over_diameter);
        }
        let (lo, hi) = wilson_interval(s, n, Z_95);
        Side {
            trials: n,
            successes: s,
            rate: s as f64 / n.max(1) as f64,
            ci95: [lo, hi],
            mean_adds_over_diameter: (!adds.is_empty()).then(|| adds.iter().sum::<f64>() / adds.len() as f64),
        }
    }
}

/// The change for one object (or `all`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Change {
    /// Object name, or `all` for the pooled trials.
    pub object: String,
    /// Baseline.
    pub baseline: Side,
    /// New.
    pub new: Side,
    /// New rate − baseline rate.
    pub rate_change: f64,
    /// Its 95 % interval (Newcombe).
    pub rate_change_ci95: [f64; 2],
    /// New − baseline mean ADD-S / diameter.
    pub adds_change: Option<f64>,
    /// Why this is a regression (empty: it is not).
    pub regressions: Vec<String>,
}

/// The comparison of two results folders.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// Per object, then `all`.
    pub changes: Vec<Change>,
    /// Differences between the runs' settings and other caveats.
    pub notes: Vec<String>,
    /// Whether any change is a regression.
    pub regressed: bool,
}

/// Newcombe's interval for p₂ − p₁ from the two Wilson intervals.
pub fn difference_interval(base: &Side, new: &Side) -> [f64; 2] {
    let d = new.rate - base.rate;
    let lo = d - ((new.rate - new.ci95[0]).powi(2) + (base.ci95[1] - base.rate).powi(2)).sqrt();
    let hi = d + ((new.ci95[1] - new.rate).powi(2) + (base.rate - base.ci95[0]).powi(2)).sqrt();
    [lo, hi]
}

fn change(object: &str, baseline: Side, new: Side, opts: &CompareOptions) -> Change {
    let ci = difference_interval(&baseline, &new);
    let adds_change = match (baseline.mean_adds_over_diameter, new.mean_adds_over_diameter) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    let mut regressions = Vec::new();
    if ci[1] < 0.0 {
        regressions.push(format!(
            "success fell {:.1} points (95 % CI {:.1} to {:.1}): significant",
            -(new.rate - baseline.rate) * 100.0,
            ci[0] * 100.0,
            ci[1] * 100.0
        ));
    }
    if let Some(d) = adds_change.filter(|&d| d > opts.adds_margin) {
        regressions.push(format!(
            "mean ADD-S / diameter grew {:.2} points, more than the {:.2}-point margin",
            d * 100.0,
            opts.adds_margin * 100.0
        ));
    }
    if baseline.mean_adds_over_diameter.is_some() && new.mean_adds_over_diameter.is_none() && new.trials > 0 {
        regressions.push("no trial produced a pose".into());
    }
    Change {
        object: object.into(),
        rate_change: new.rate - baseline.rate,
        rate_change_ci95: ci,
        adds_change,
        baseline,
        new,
        regressions,
    }
}

/// Compares the results folders `baseline` and `new`. They must hold trials of the same
/// objects; other differences in their settings are listed in [`Comparison::notes`].
pub fn compare_dirs(baseline: &Path, new: &Path, opts: &CompareOptions) -> Result<Comparison, RunError> {
    let (m1, r1, d1) = load_dir(baseline)?;
    let (m2, r2, d2) = load_dir(new)?;
    let incompatible = |message: String| RunError::Corrupt { path: new.into(), line: None, message };
    let (o1, o2): (BTreeSet<&String>, BTreeSet<&String>) = (m1.objects.iter().collect(), m2.objects.iter().collect());
    if o1 != o2 {
        return Err(incompatible(format!(
            "cannot compare with {}: the objects differ ({} vs {}); compare runs of the same objects",
            baseline.display(),
            m1.objects.join(", "),
            m2.objects.join(", ")
        )));
    }
    for (dir, records) in [(baseline, &r1), (new, &r2)] {
        if records.is_empty() {
            return Err(RunError::Corrupt {
                path: dir.into(),
                line: None,
                message: "holds no finished trials, so there is nothing to compare".into(),
            });
        }
    }
    let mut notes: Vec<String> = m1.differences(&m2).into_iter().map(|d| format!("settings differ: {d}")).collect();
    notes.extend(d1.into_iter().chain(d2));
    for (dir, m, r) in [(baseline, &m1, &r1), (new, &m2, &r2)] {
        if r.len() < m.total_trials() {
            notes.push(format!("{} is incomplete: {} of {} trials", dir.display(), r.len(), m.total_trials()));
        }
    }
    let mut changes: Vec<Change> = m1
        .objects
        .iter()
        .map(|o| {
            change(
                o,
                Side::of(r1.iter().filter(|r| &r.object == o)),
                Side::of(r2.iter().filter(|r| &r.object == o)),
                opts,
            )
        })
        .collect();
    changes.push(change("all", Side::of(r1.iter()), Side::of(r2.iter()), opts));
    let regressed = changes.iter().any(|c| !c.regressions.is_empty());
    Ok(Comparison { changes, notes, regressed })
}

/// The comparison as text.
pub fn format_comparison(c: &Comparison) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<8} {:>22} {:>22} {:>24} {:>12}  verdict",
        "object", "baseline success", "new success", "change (95 % CI)", "ΔADD-S/D"
    );
    for ch in &c.changes {
        let side = |x: &Side| format!("{}/{} {:>5.1}%", x.successes, x.trials, x.rate * 100.0);
        let _ = writeln!(
            s,
            "{:<8} {:>22} {:>22} {:>+7.1} ({:>+6.1}, {:>+6.1}) {:>12}  {}",
            ch.object,
            side(&ch.baseline),
            side(&ch.new),
            ch.rate_change * 100.0,
            ch.rate_change_ci95[0] * 100.0,
            ch.rate_change_ci95[1] * 100.0,
            ch.adds_change.map_or("-".into(), |d| format!("{:+.2}", d * 100.0)),
            if ch.regressions.is_empty() {
                "ok".to_string()
            } else {
                format!("REGRESSION: {}", ch.regressions.join("; "))
            }
        );
    }
    for n in &c.notes {
        let _ = writeln!(s, "note: {n}");
    }
    let _ = writeln!(s, "{}", if c.regressed { "verdict: regression" } else { "verdict: no significant regression" });
    s
}
