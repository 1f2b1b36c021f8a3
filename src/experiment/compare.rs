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

/// One side's outcome of a trial whose outcome differs between the runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// Succeeded.
    pub success: bool,
    /// Failure reason.
    pub reason: Option<String>,
    /// The phase it failed in.
    pub failed_in: Option<String>,
    /// The failure's account.
    pub detail: Option<String>,
}

impl Outcome {
    fn of(r: &TrialRecord) -> Self {
        Outcome {
            success: r.success,
            reason: r.reason.clone(),
            failed_in: r.failed_in.clone(),
            detail: r.detail.clone(),
        }
    }
}

/// A trial (same index and seed in both runs) that succeeded in one run and failed in the other.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Flip {
    /// Trial index.
    pub trial: usize,
    /// Object.
    pub object: String,
    /// Baseline outcome.
    pub baseline: Outcome,
    /// New outcome.
    pub new: Outcome,
}

/// The object's drift in the hand over the hold, for trials that succeeded in both runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DriftGap {
    /// Object.
    pub object: String,
    /// Trials that succeeded in both runs with a drift on record.
    pub trials: usize,
    /// Baseline drift: translation (metres) and rotation (radians), medians.
    pub baseline: [f64; 2],
    /// New drift, medians.
    pub new: [f64; 2],
    /// Median over trials of new − baseline drift, translation and rotation.
    pub median_change: [f64; 2],
}

/// The comparison of two results folders.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// Per object, then `all`.
    pub changes: Vec<Change>,
    /// Trials whose outcome differs (matched by trial index and seed).
    pub flips: Vec<Flip>,
    /// Per object, the drift in the hand over the hold where both runs succeeded.
    pub drift: Vec<DriftGap>,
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
    fn engines(r: &[TrialRecord]) -> BTreeSet<&str> {
        r.iter().map(|r| r.engine.as_str()).collect()
    }
    let (e1, e2) = (engines(&r1), engines(&r2));
    if e1 != e2 {
        notes.push(format!(
            "engines: baseline {}, new {}",
            e1.into_iter().collect::<Vec<_>>().join(", "),
            e2.into_iter().collect::<Vec<_>>().join(", ")
        ));
    }
    let (flips, drift, unmatched) = paired(&m1.objects, &r1, &r2);
    if unmatched > 0 {
        notes.push(format!(
            "{unmatched} trials of one run have no trial of the same index and seed in the other, so they are not paired"
        ));
    }
    Ok(Comparison { changes, flips, drift, notes, regressed })
}

/// Pairs the trials of two runs by index and seed: the ones whose outcome differs, the drift
/// per object where both succeeded, and how many trials found no partner.
fn paired(objects: &[String], r1: &[TrialRecord], r2: &[TrialRecord]) -> (Vec<Flip>, Vec<DriftGap>, usize) {
    use std::collections::BTreeMap;
    let by_trial: BTreeMap<usize, &TrialRecord> = r2.iter().map(|r| (r.trial, r)).collect();
    let mut flips = Vec::new();
    let mut both: BTreeMap<&str, Vec<([f64; 2], [f64; 2])>> = BTreeMap::new();
    let mut matched = 0;
    for a in r1 {
        let Some(b) = by_trial.get(&a.trial).filter(|b| b.seed == a.seed && b.object == a.object) else { continue };
        matched += 1;
        if a.success != b.success {
            flips.push(Flip {
                trial: a.trial,
                object: a.object.clone(),
                baseline: Outcome::of(a),
                new: Outcome::of(b),
            });
        } else if let (true, Some(da), Some(db)) = (a.success, a.hold_drift, b.hold_drift) {
            both.entry(a.object.as_str())
                .or_default()
                .push(([da.translation_m, da.rotation_rad], [db.translation_m, db.rotation_rad]));
        }
    }
    let median = |v: Vec<f64>| crate::metrics::summary::Stats::new(&v).median;
    let drift = objects
        .iter()
        .filter_map(|o| {
            let pairs = both.get(o.as_str())?;
            let col = |f: &dyn Fn(&([f64; 2], [f64; 2])) -> f64| median(pairs.iter().map(f).collect());
            Some(DriftGap {
                object: o.clone(),
                trials: pairs.len(),
                baseline: [col(&|p| p.0[0]), col(&|p| p.0[1])],
                new: [col(&|p| p.1[0]), col(&|p| p.1[1])],
                median_change: [col(&|p| p.1[0] - p.0[0]), col(&|p| p.1[1] - p.0[1])],
            })
        })
        .collect();
    (flips, drift, r1.len() + r2.len() - 2 * matched)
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
    if !c.drift.is_empty() {
        let _ = writeln!(s, "\nobject in the hand over the hold, trials held in both (medians):");
        let _ = writeln!(
            s,
            "{:<8} {:>7} {:>20} {:>20} {:>20}",
            "object", "trials", "baseline mm / deg", "new mm / deg", "change mm / deg"
        );
        for d in &c.drift {
            let pair = |v: [f64; 2]| format!("{:.2} / {:.2}", v[0] * 1e3, v[1].to_degrees());
            let _ = writeln!(
                s,
                "{:<8} {:>7} {:>20} {:>20} {:>20}",
                d.object,
                d.trials,
                pair(d.baseline),
                pair(d.new),
                pair(d.median_change)
            );
        }
    }
    if !c.flips.is_empty() {
        let _ = writeln!(s, "\ntrials whose outcome differs ({}):", c.flips.len());
        let side = |o: &Outcome| match (&o.reason, &o.failed_in) {
            _ if o.success => "success".to_string(),
            (Some(r), Some(p)) => format!("{r} in {p}"),
            (Some(r), None) => r.clone(),
            _ => "failed".into(),
        };
        for f in &c.flips {
            let detail =
                f.baseline.detail.as_ref().or(f.new.detail.as_ref()).map_or(String::new(), |d| format!(": {d}"));
            let _ = writeln!(
                s,
                "  trial {:>5} {:<8} baseline {:<28} new {}{}",
                f.trial,
                f.object,
                side(&f.baseline),
                side(&f.new),
                detail
            );
        }
    }
    for n in &c.notes {
        let _ = writeln!(s, "note: {n}");
    }
    let _ = writeln!(s, "{}", if c.regressed { "verdict: regression" } else { "verdict: no significant regression" });
    s
}
