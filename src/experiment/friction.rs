//! Grasp success against the pad–object friction a trial drew: per object, the success at
//! each friction value, the μ at which success falls below 50 %, and Coulomb's estimate of
//! the μ the grip needed (the weight over the summed pad normal force while lifting).

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;

use super::trial::TrialRecord;
use crate::metrics::summary::{Z_95, wilson_interval};
use crate::sim::spec::STANDARD_GRAVITY;

/// File name of the friction plot in a sweep folder.
pub const FRICTION_PNG: &str = "friction.png";

/// Success at one friction value.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FrictionLevel {
    /// Pad–object sliding friction.
    pub mu: f64,
    /// Trials.
    pub trials: usize,
    /// Successes.
    pub successes: usize,
    /// Success rate.
    pub rate: f64,
    /// 95 % Wilson interval.
    pub ci95: [f64; 2],
}

/// One object's success against friction.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FrictionCurve {
    /// By friction, ascending.
    pub levels: Vec<FrictionLevel>,
    /// The friction at which success crosses 50 % going down (linear between the tested
    /// values bracketing the highest crossing); `None` when it never does within the range.
    pub mu_50: Option<f64>,
    /// Why `mu_50` is missing: success stays above, or below, 50 % at every tested friction.
    pub note: Option<String>,
    /// Coulomb's estimate of the friction needed: the median over trials of m·g over the mean
    /// summed pad normal force while lifting (a pure pinch against gravity; moments on the
    /// grip raise the real need).
    pub coulomb_mu: Option<f64>,
}

/// The friction curves of `records`, per object; empty when fewer than two friction values
/// were tried.
pub fn friction_curves(records: &[TrialRecord]) -> BTreeMap<String, FrictionCurve> {
    let mut by: BTreeMap<&str, BTreeMap<u64, (f64, usize, usize)>> = BTreeMap::new();
    let mut need: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    for r in records {
        // Frictions are drawn values: group them exactly (a sweep's points repeat one value).
        let e = by.entry(&r.object).or_default().entry(r.friction.to_bits()).or_insert((r.friction, 0, 0));
        e.1 += 1;
        e.2 += r.success as usize;
        if let Some(&grip) = r.grip_force_n.get("lift").filter(|g| **g > 0.0) {
            need.entry(&r.object).or_default().push(r.object_mass_kg * STANDARD_GRAVITY / grip);
        }
    }
    let mut out = BTreeMap::new();
    for (name, levels) in by {
        let mut levels: Vec<FrictionLevel> = levels
            .into_values()
            .map(|(mu, trials, successes)| {
                let (lo, hi) = wilson_interval(successes, trials, Z_95);
                FrictionLevel { mu, trials, successes, rate: successes as f64 / trials as f64, ci95: [lo, hi] }
            })
            .collect();
        levels.sort_by(|a, b| a.mu.total_cmp(&b.mu));
        if levels.len() < 2 {
            continue;
        }
        let crossing = levels.windows(2).rev().find(|w| w[0].rate < 0.5 && w[1].rate >= 0.5);
        let mu_50 = crossing.map(|w| w[0].mu + (0.5 - w[0].rate) / (w[1].rate - w[0].rate) * (w[1].mu - w[0].mu));
        let note = match mu_50 {
            Some(_) => None,
            None if levels.iter().all(|l| l.rate >= 0.5) => Some("at or above 50 % at every friction tried".into()),
            None => Some("below 50 % at every friction tried".into()),
        };
        let coulomb_mu = need.get_mut(name).filter(|v| !v.is_empty()).map(|v| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        });
        out.insert(name.to_string(), FrictionCurve { levels, mu_50, note, coulomb_mu });
    }
    out
}

/// The curves as a text table.
pub fn format_friction(curves: &BTreeMap<String, FrictionCurve>) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let Some(first) = curves.values().next() else { return s };
    let mus: Vec<f64> = first.levels.iter().map(|l| l.mu).collect();
    let _ = writeln!(s, "success by pad–object friction μ:");
    let head: String = mus.iter().map(|m| format!("{:>8}", format!("μ {m}"))).collect();
    let _ = writeln!(s, "{:<10}{head} {:>10} {:>12}", "object", "μ at 50 %", "Coulomb μ");
    for (name, c) in curves {
        let cells: String = c.levels.iter().map(|l| format!("{:>7.0}%", 100.0 * l.rate)).collect();
        let at = c.mu_50.map_or_else(|| "-".to_string(), |m| format!("{m:.2}"));
        let coulomb = c.coulomb_mu.map_or_else(|| "-".to_string(), |m| format!("{m:.2}"));
        let _ = writeln!(
            s,
            "{name:<10}{cells} {at:>10} {coulomb:>12}{}",
            c.note.as_ref().map_or(String::new(), |n| format!("  ({n})"))
        );
    }
    s
}

/// Plots success against friction, one line per object with Wilson bars and Coulomb's
/// estimate as a mark on the axis.
#[cfg(feature = "plot")]
pub fn plot_friction(curves: &BTreeMap<String, FrictionCurve>, path: &Path) -> Result<(), super::report::PlotError> {
    use super::report::PlotError;
    use plotters::prelude::*;
    super::report::register_plot_font();
    let e = |e: &dyn std::fmt::Display| PlotError(format!("{}: cannot draw the plot: {e}", path.display()));
    let root = BitMapBackend::new(path, (760, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let x_max = curves.values().flat_map(|c| c.levels.iter().map(|l| l.mu)).fold(0.0f64, f64::max) * 1.05;
    let mut chart = ChartBuilder::on(&root)
        .caption("grasp success against pad–object friction (triangles: Coulomb's μ)", ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..x_max.max(0.1), -0.05..1.05)
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc("pad–object sliding friction μ")
        .y_desc("P(success)")
        .light_line_style(WHITE)
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|x| e(&x))?;
    for (k, (name, c)) in curves.iter().enumerate() {
        let col = Palette99::pick(k).to_rgba();
        for l in &c.levels {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(l.mu, l.ci95[0]), (l.mu, l.ci95[1])],
                    col.mix(0.4),
                )))
                .map_err(|x| e(&x))?;
        }
        chart
            .draw_series(LineSeries::new(c.levels.iter().map(|l| (l.mu, l.rate)), col.stroke_width(2)))
            .map_err(|x| e(&x))?
            .label(name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], col.stroke_width(2)));
        chart.draw_series(c.levels.iter().map(|l| Circle::new((l.mu, l.rate), 3, col.filled()))).map_err(|x| e(&x))?;
        if let Some(mu) = c.coulomb_mu {
            chart.draw_series(std::iter::once(TriangleMarker::new((mu, -0.02), 6, col.filled()))).map_err(|x| e(&x))?;
        }
    }
    chart
        .configure_series_labels()
        .label_font(("sans-serif", 13))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .map_err(|x| e(&x))?;
    root.present().map_err(|x| e(&x))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(object: &str, friction: f64, success: bool) -> TrialRecord {
        let line = format!(
            r#"{{"trial":0,"seed":0,"object":"{object}","perception":"oracle","friction":{friction},"mass_scale":1.0,
            "object_mass_kg":0.5,"true_pose":[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]],"estimated_pose":null,
            "adds_m":null,"adds_over_diameter":null,"confidence":null,"grasp":null,"success":{success},
            "reason":null,"detail":null,"height_gain_m":0.0,"pads_in_contact":0,"grip_force_n":{{"lift":9.81}},
            "timings_s":{{"settle":0,"render":0,"estimate":0,"plan":0,"execute":0,"total":0}}}}"#
        );
        serde_json::from_str(&line).expect("a record")
    }

    #[test]
    fn the_fifty_percent_friction_is_interpolated_and_coulomb_is_weight_over_grip() {
        let mut rs = Vec::new();
        for (mu, wins) in [(0.2, 0), (0.4, 1), (0.6, 3), (0.8, 4)] {
            for k in 0..4 {
                rs.push(record("box", mu, k < wins));
            }
        }
        let c = &friction_curves(&rs)["box"];
        assert_eq!(c.levels.iter().map(|l| l.successes).collect::<Vec<_>>(), [0, 1, 3, 4]);
        // 25 % at 0.4 and 75 % at 0.6: 50 % halfway.
        assert!((c.mu_50.unwrap() - 0.5).abs() < 1e-12);
        // m g / ΣN = 0.5 · 9.81 / 9.81.
        assert!((c.coulomb_mu.unwrap() - 0.5).abs() < 1e-12);
        let all = vec![record("cup", 0.2, false), record("cup", 0.8, false)];
        assert_eq!(friction_curves(&all)["cup"].mu_50, None);
        assert!(friction_curves(&[record("cup", 0.2, true)]).is_empty(), "one friction is no curve");
    }
}
