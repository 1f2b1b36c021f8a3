//! MuJoCo's OpenGL renderer (feature `mujoco-gl`) against the CPU rasterizer: the two backends
//! agree on every paper object's segmentation and depth. Skips, saying so, where no OpenGL
//! context can be made.

use grasp_testbed::experiment::dataset::image_rng;
use grasp_testbed::experiment::placement::table_pose;
use grasp_testbed::render::mujoco_gl::{GlRenderError, MujocoGlRenderer};
use grasp_testbed::render::{Frame, Outputs, SceneRenderer, seg};
use grasp_testbed::sim::Physics;
use grasp_testbed::sim::Sim;

use crate::common::*;

/// Least intersection-over-union of an object's mask between the backends.
const MIN_IOU: f64 = 0.98;
/// Largest depth difference on pixels both call the object, metres.
const MAX_DEPTH_DIFF: f64 = 1e-3;

/// Agreement of one object in one frame pair.
struct Agreement {
    iou: f64,
    cpu_px: usize,
    gl_px: usize,
    /// |depth difference| on the common pixels, sorted.
    diffs: Vec<f64>,
}

fn compare(cpu: &Frame, gl: &Frame, id: u16) -> Agreement {
    assert_eq!((cpu.width, cpu.height), (gl.width, gl.height));
    let (mut inter, mut union, mut cpu_px, mut gl_px) = (0usize, 0usize, 0usize, 0usize);
    let mut diffs = Vec::new();
    for k in 0..cpu.seg.len() {
        let (a, b) = (cpu.seg[k] == id, gl.seg[k] == id);
        cpu_px += a as usize;
        gl_px += b as usize;
        union += (a || b) as usize;
        if a && b {
            inter += 1;
            diffs.push((cpu.depth[k] as f64 - gl.depth[k] as f64).abs());
        }
    }
    diffs.sort_by(f64::total_cmp);
    Agreement { iou: inter as f64 / union.max(1) as f64, cpu_px, gl_px, diffs }
}

/// The `p` quantile of sorted values; infinite when there are none (no common pixel).
fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() { f64::INFINITY } else { sorted[((sorted.len() - 1) as f64 * p).round() as usize] }
}

#[test]
fn mujoco_gl_agrees_with_the_rasterizer() {
    let scenario = paper_scenario();
    let mut failures = Vec::new();
    for (k, spec) in scenario.objects.iter().enumerate() {
        let scene = paper_scene(&spec.name);
        let mut gl = match MujocoGlRenderer::new(&scene) {
            Ok(r) => r,
            Err(GlRenderError::NoContext(reason)) => {
                println!("SKIPPED: no OpenGL context ({reason}); run under Xvfb (xvfb-run) or with EGL");
                return;
            }
            Err(e) => panic!("MuJoCo's renderer: {e}"),
        };
        let obj = &scene.spec.objects[0].0;
        let mut sim = Sim::new(scene.clone());
        sim.set_object_pose(0, &table_pose(obj, &scenario.placement, &mut image_rng(scenario.seed, k as u32)));
        sim.forward();
        sim.settle(scenario.placement.settle_s.max(0.5), 2e-3).unwrap();
        let cpu = scene.renderer();
        let id = seg::object_id(0);
        for c in 0..scene.cameras().len() {
            let a = cpu.render(&sim, c, Outputs::default()).unwrap();
            let b = gl.render(&sim, c, Outputs { rgb: true }).unwrap();
            let rgb = b.rgb.as_ref().expect("RGB was asked for");
            assert_eq!(rgb.len(), 3 * b.width * b.height);
            let ag = compare(&a, &b, id);
            let (p50, p99, max) = (percentile(&ag.diffs, 0.5), percentile(&ag.diffs, 0.99), percentile(&ag.diffs, 1.0));
            println!(
                "{} {}: IoU {:.4} (cpu {} px, gl {} px), |Δdepth| median {:.2e} m, p99 {:.2e} m, max {:.2e} m over {} px",
                spec.name,
                scene.cameras()[c].name,
                ag.iou,
                ag.cpu_px,
                ag.gl_px,
                p50,
                p99,
                max,
                ag.diffs.len()
            );
            let same = a.seg.iter().zip(&b.seg).filter(|(x, y)| x == y).count();
            println!("  whole frame: {:.3} % of pixels carry the same id", 100.0 * same as f64 / a.seg.len() as f64);
            if ag.cpu_px < 100 {
                failures.push(format!("{} {}: object barely visible ({} px)", spec.name, c, ag.cpu_px));
            }
            if ag.iou < MIN_IOU {
                failures.push(format!("{} cam {c}: IoU {:.4} < {MIN_IOU}", spec.name, ag.iou));
            }
            if max > MAX_DEPTH_DIFF {
                failures
                    .push(format!("{} cam {c}: depth differs by up to {max:.2e} m > {MAX_DEPTH_DIFF} m", spec.name));
            }
        }
    }
    assert!(failures.is_empty(), "the backends disagree:\n{}", failures.join("\n"));
}
