//! `grasp-testbed eval`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::Context;
use clap::Args;

use grasp_testbed::estimator::{EstimatorConfig, Method, TemplateParams};
use grasp_testbed::experiment::evaluate::{self, EstimatorPool, Report};
use grasp_testbed::experiment::scenario::SegmenterKind;
use grasp_testbed::experiment::{Scenario, setup};
use grasp_testbed::names::Named;
use grasp_testbed::segmentation::NoiseModel;

/// Evaluate the pose estimator on a BOP-format dataset or on the paper's synthetic protocol.
///
/// Prints per object ADD-S mean ± std, success at 10/15/20 % of the diameter, MSSD success
/// at 10 %, median translation and rotation errors, and time per image.
///
/// Examples:
///   `grasp-testbed eval --synthetic --scenes 100 --seed 1`
///   `grasp-testbed eval --dataset out/bop --cameras 2 --method paper --results out/paper.csv`
#[derive(Args, Debug)]
pub struct EvalArgs {
    /// A BOP-format dataset folder (ours, or single-camera ones such as LINEMOD).
    #[arg(long, conflicts_with = "synthetic")]
    pub dataset: Option<PathBuf>,
    /// Generate the paper's synthetic protocol on the fly (free poses, both cameras).
    #[arg(long)]
    pub synthetic: bool,
    /// Scenario for `--synthetic` (objects and cameras).
    #[arg(long, default_value_os_t = super::default_scenario())]
    pub scenario: PathBuf,
    /// Images per object for `--synthetic`.
    #[arg(long, default_value_t = 100, value_parser = super::count_in(1, 100_000))]
    pub scenes: usize,
    /// Seed for `--synthetic` and the noise model.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Cameras used: 1 (camera 1 alone) or 2. Default: 2 for `--synthetic`, for a dataset that
    /// declares its camera pair (this tool's) and with `--pair-scenes`; 1 for any other dataset.
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=2))]
    pub cameras: Option<u8>,
    /// Two-camera evaluation of a BOP dataset: scene A is camera 1 and scene B camera 2 of the
    /// same instants (the same im_id in both).
    #[arg(long, value_name = "A,B", value_parser = parse_pair)]
    pub pair_scenes: Option<(u32, u32)>,
    /// Estimation method.
    #[arg(long, default_value = "refined", value_parser = super::named::<Method>())]
    pub method: Method,
    /// Segmentation noise: perfect or realistic (about 2 px of boundary error).
    #[arg(long, default_value = "perfect")]
    pub noise: String,
    /// Template views on the sphere.
    #[arg(long, default_value_t = 200, value_parser = super::count_in(20, 5000))]
    pub views: usize,
    /// Refined: template views kept as hypotheses.
    #[arg(long, default_value_t = EstimatorConfig::default().top_views, value_parser = super::count_in(1, 5000))]
    pub top_views: usize,
    /// Refined: hypotheses refined in 6 DoF.
    #[arg(long, default_value_t = EstimatorConfig::default().refine_hypotheses, value_parser = super::count_in(1, 5000))]
    pub refine_hypotheses: usize,
    /// Refined: refinement iterations.
    #[arg(long, default_value_t = EstimatorConfig::default().refine_iterations)]
    pub refine_iterations: usize,
    /// Use `mask/` (full silhouettes) instead of `mask_visib/` for datasets.
    #[arg(long)]
    pub full_masks: bool,
    /// Write a BOP results CSV to this file, or into this folder under the name BOP's
    /// submission rules expect, `METHOD_DATASET-test.csv` (METHOD `silhouette-refined` or
    /// `silhouette-paper`, DATASET the dataset folder's name or `synthetic`).
    #[arg(long)]
    pub results: Option<PathBuf>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// Print every image's errors (scene, image, object, ADD-S, MSSD, te, re, confidence).
    #[arg(long)]
    pub per_image: bool,
    /// Template cache folder.
    #[arg(long, default_value = ".cache/templates")]
    pub cache: PathBuf,
    /// Where the masks come from: the dataset's (or renderer's) ground truth, or a network on
    /// the RGB images (`learned`: a `train-seg` model folder; `onnx`: an ONNX file).
    #[arg(long, default_value = "ground_truth", value_parser = super::named::<SegmenterKind>())]
    pub segmenter: SegmenterKind,
    /// The segmenter's model, for `--segmenter learned|onnx`.
    #[arg(long, required_if_eq_any = [("segmenter", "learned"), ("segmenter", "onnx")])]
    pub segmenter_model: Option<PathBuf>,
}

/// `METHOD_DATASET-test.csv`: BOP's name for a results file (no `_` inside either part).
fn submission_name(args: &EvalArgs) -> String {
    use grasp_testbed::names::Named;
    let dataset = args
        .dataset
        .as_ref()
        .and_then(|d| d.canonicalize().ok()?.file_name()?.to_str().map(str::to_lowercase))
        .unwrap_or_else(|| "synthetic".into());
    format!("silhouette-{}_{}-test.csv", args.method.name(), dataset.replace('_', "-"))
}

fn parse_pair(text: &str) -> Result<(u32, u32), String> {
    let bad = || format!("`{text}`: expected two scene ids A,B, e.g. 1,2");
    let (a, b) = text.split_once(',').ok_or_else(bad)?;
    let (a, b) = (a.trim().parse().map_err(|_| bad())?, b.trim().parse().map_err(|_| bad())?);
    if a == b {
        return Err(format!("`{text}`: the two cameras' scenes must differ"));
    }
    Ok((a, b))
}

/// Runs the subcommand.
pub fn run(mut args: EvalArgs, models: &Path) -> anyhow::Result<ExitCode> {
    let noise = NoiseModel::from_name(&args.noise)
        .with_context(|| format!("--noise '{}': allowed are perfect, realistic", args.noise))?;
    let config = EstimatorConfig {
        method: args.method,
        templates: TemplateParams { views: args.views, ..Default::default() },
        top_views: args.top_views,
        refine_hypotheses: args.refine_hypotheses,
        refine_iterations: args.refine_iterations,
        ..Default::default()
    };
    let cameras_wanted = args.cameras.map_or_else(
        || match &args.dataset {
            Some(dir) if args.pair_scenes.is_none() && evaluate::declared_camera_pair(dir).is_none() => 1,
            _ => 2,
        },
        usize::from,
    );
    args.cameras = Some(cameras_wanted as u8);
    let model = setup::load_class_map_model(args.segmenter, args.segmenter_model.as_deref())?;
    let (samples, objects) = if let Some(dir) = &args.dataset {
        evaluate::load_bop(
            dir,
            cameras_wanted,
            args.pair_scenes,
            None,
            !args.full_masks,
            &noise,
            args.seed,
            model.as_deref(),
        )?
    } else if args.synthetic {
        let scenario = Scenario::load(&args.scenario)?;
        let scene = Arc::new(setup::build_scene(&scenario, setup::build_objects(&scenario)?, models)?);
        let names: Vec<String> = scene.objects().map(|o| o.name.clone()).collect();
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        let segmenter = setup::build_segmenter(args.segmenter, &noise, model.as_ref(), &names)?;
        let samples = evaluate::synthetic_samples(&scene, args.scenes, args.seed, segmenter.as_ref())?;
        (samples, evaluate::scene_objects(&scene))
    } else {
        anyhow::bail!("give --dataset DIR or --synthetic");
    };
    if samples.is_empty() {
        anyhow::bail!("nothing to evaluate: no image holds an object to estimate");
    }
    // What the data allows: a one-camera dataset evaluates with one camera, whatever was asked.
    let cameras = samples.iter().map(|s| s.cameras.len()).min().unwrap_or(1).min(cameras_wanted);
    let pool = EstimatorPool::new(config, Some(&args.cache));
    let results = evaluate::evaluate(&samples, &objects, &pool, cameras_wanted);
    let report = evaluate::summarize(&results, &objects);
    if let Some(given) = &args.results {
        let path = if given.is_dir() { given.join(submission_name(&args)) } else { given.clone() };
        let path = &path;
        grasp_testbed::bop::save_results_csv(path, &evaluate::result_rows(&results))?;
        eprintln!("wrote {}", path.display());
    }
    if args.per_image {
        for r in &results {
            let name = objects.get(&r.obj_id).map(|o| o.name.as_str()).unwrap_or("?");
            let d = objects.get(&r.obj_id).map(|o| o.model.diameter).unwrap_or(1.0);
            match (r.adds_m, r.mssd_m, r.te_m, r.re_rad) {
                (Some(a), Some(m), Some(t), Some(re)) => eprintln!(
                    "{:06} {:06} {:<8} ADD-S {:6.2}%D MSSD {:6.2}%D te {:6.1} mm re {:6.1}° conf {:.3}{}",
                    r.scene_id,
                    r.im_id,
                    name,
                    100.0 * a / d,
                    100.0 * m / d,
                    t * 1e3,
                    re.to_degrees(),
                    r.score,
                    if r.partial { " partial (a camera left out)" } else { "" }
                ),
                _ => eprintln!(
                    "{:06} {:06} {:<8} refused: {}",
                    r.scene_id,
                    r.im_id,
                    name,
                    r.error.as_deref().unwrap_or("")
                ),
            }
        }
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_table(&report, &args, cameras);
    }
    if model.is_some() {
        print_mask_iou(&samples, &objects, args.segmenter.name());
    }
    Ok(ExitCode::SUCCESS)
}

/// Mean mask IoU per object of the segmenter's masks against the ground truth (BOP's
/// `mask_visib/`, or the renderer's visible pixels), where there is ground truth.
fn print_mask_iou(
    samples: &[evaluate::Sample],
    objects: &std::collections::BTreeMap<u32, evaluate::EvalObject>,
    segmenter: &str,
) {
    let mut per: std::collections::BTreeMap<&str, (usize, f64)> = std::collections::BTreeMap::new();
    for s in samples {
        let name = objects.get(&s.obj_id).map_or("?", |o| o.name.as_str());
        for iou in s.mask_iou.iter().flatten() {
            let e = per.entry(name).or_default();
            e.0 += 1;
            e.1 += iou;
        }
    }
    if per.is_empty() {
        println!("mask IoU: no ground-truth masks to compare the {segmenter} segmenter with");
        return;
    }
    println!("mask IoU of the {segmenter} segmenter against the ground truth:");
    for (name, (n, sum)) in per {
        println!("  {name:<20} {:.3}  ({n} masks)", sum / n as f64);
    }
}

fn print_table(r: &Report, args: &EvalArgs, cameras: usize) {
    println!("method {:?}, {} camera(s), noise {}, {} views", args.method, cameras, args.noise, args.views);
    let width = super::name_width(r.objects.keys(), 10);
    println!(
        "{:<width$} {:>5} {:>18} {:>7} {:>7} {:>7} {:>9} {:>7} {:>8} {:>8} {:>7} {:>8} {:>8} {:>7} {:>7}",
        "object",
        "n",
        "ADD-S mm",
        "<10%D",
        "<15%D",
        "<20%D",
        "MSSD<10%",
        "AR_VSD",
        "AR_MSSD",
        "AR_MSPD",
        "AR",
        "te mm",
        "re °",
        "refused",
        "partial"
    );
    let or_dash = |v: Option<f64>, scale: f64, prec: usize| v.map_or("-".into(), |v| format!("{:.*}", prec, v * scale));
    let percent = |v: Option<f64>| v.map_or("-".into(), |v| format!("{:.1}%", 100.0 * v));
    let row = |name: &str, s: &grasp_testbed::experiment::evaluate::ObjectSummary| {
        // No estimate at all is shown as refused, never as a perfect 0.0.
        let adds = match (s.adds_mean_m, s.adds_std_m) {
            (Some(m), Some(sd)) => format!("{:>9.1} ± {:>6.1}", m * 1e3, sd * 1e3),
            _ => format!("{:>18}", "all refused"),
        };
        println!(
            "{:<width$} {:>5} {adds} {:>6.1}% {:>6.1}% {:>6.1}% {:>8.1}% {:>7} {:>7.1}% {:>7.1}% {:>7} {:>8} {:>8} {:>7} {:>7}",
            name,
            s.n,
            100.0 * s.success_10,
            100.0 * s.success_15,
            100.0 * s.success_20,
            100.0 * s.mssd_success_10,
            percent(s.recall.ar_vsd),
            100.0 * s.recall.ar_mssd,
            100.0 * s.recall.ar_mspd,
            percent(s.recall.ar),
            or_dash(s.median_te_m, 1e3, 1),
            or_dash(s.median_re_deg, 1.0, 2),
            s.refused,
            s.partial
        )
    };
    for (name, s) in &r.objects {
        row(name, s);
    }
    row("mean", &r.mean);
    let d = &r.dataset;
    println!(
        "dataset (all {} targets, as eval_bop19_pose.py): AR {} = mean(AR_VSD {}, AR_MSSD {:.1}%, AR_MSPD {:.1}%)",
        r.mean.n,
        percent(d.ar),
        percent(d.ar_vsd),
        100.0 * d.ar_mssd,
        100.0 * d.ar_mspd
    );
    if d.ar_vsd.is_none() {
        println!("(no VSD: the dataset has no depth/ images)");
    }
    println!("time per image {:.2} ms (all cores)", r.time_per_image_s * 1e3);
}
