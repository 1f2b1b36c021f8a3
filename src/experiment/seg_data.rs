//! Domain-randomised training frames for the learned segmenter: the scenario's own scene
//! (table, robot, cameras), one to three of its objects at rest on the table (or, in a chosen
//! share of the training frames, free in the air and turned at random), and everything
//! a real camera varies drawn at random, so the network learns shapes rather than the
//! testbed's shading (Tobin et al., "Domain randomization", IROS 2017).
//!
//! Per frame: the table's and floor's colours and an image-space texture on the table, the
//! background, the robot's colours (its own, grey or painted), a colour jitter of the
//! objects, one to three directional lights (direction, intensity) and the ambient term, the
//! light's colour, the camera's pose (about 1.5° and 1 cm), up to four distractor primitives,
//! a random occluding patch, sensor noise, blur and JPEG artefacts. Labels are the renderer's
//! ids: class `i + 1` for object `i` of the scene, 0 for everything else.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;

use super::Scenario;
use super::placement::{free_pose, separated_table_poses, table_pose};
use crate::geometry::{Camera, Pose, shapes};
use crate::render::raster::{DrawItem, Lighting, Outputs, RenderMesh};
use crate::render::seg;
use crate::sim::mujoco::{Scene, Sim};
use crate::sim::physics::{Physics, SimError};

/// One randomised frame and its class labels.
#[derive(Clone, Debug, PartialEq)]
pub struct LabelledFrame {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// RGB8, row-major.
    pub rgb: Vec<u8>,
    /// Class per pixel: 0 background, `i + 1` object `i` of the scene.
    pub labels: Vec<u8>,
    /// The classes of the objects placed in the frame (some may be hidden).
    pub placed: Vec<u8>,
}

impl LabelledFrame {
    /// The mask of class `class`.
    pub fn mask(&self, class: u8) -> crate::segmentation::Mask {
        crate::segmentation::Mask {
            width: self.width,
            height: self.height,
            data: self.labels.iter().map(|&l| l == class).collect(),
        }
    }
}

/// A frame the simulation could not settle, left out.
#[derive(Clone, Debug, PartialEq)]
pub struct SkippedFrame {
    /// Its split.
    pub split: Split,
    /// Its index in the split.
    pub index: u64,
    /// What the simulation said.
    pub error: String,
}

/// The frames rendered, in index order, and those skipped.
#[derive(Clone, Debug, Default)]
pub struct RenderedFrames {
    /// The frames.
    pub frames: Vec<LabelledFrame>,
    /// The frames left out, in index order.
    pub skipped: Vec<SkippedFrame>,
}

/// Which frames of a generator: training and validation draw from separate streams, so a
/// validation frame is never a training frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Split {
    /// Frames to learn from.
    Training,
    /// Frames to measure on.
    Validation,
    /// Placements of the scene check, the scene as a trial shows it
    /// ([`FrameGenerator::scene_frames`]); a skipped one's index is its stream, placement ×
    /// objects + object. [`FrameGenerator::frame`] of this split is a randomised resting frame,
    /// as of the validation split.
    Scene,
}

/// Renders randomised frames of a scene holding every object of a scenario.
pub struct FrameGenerator<'a> {
    scenario: &'a Scenario,
    scene: Arc<Scene>,
    renderer: crate::sim::SceneRenderer,
    seed: u64,
    free_fraction: f64,
}

/// Border, pixels, that a free object keeps from the frame's edges ([`free_pose`]).
const FREE_MARGIN_PX: f64 = 4.0;

/// Whether training frame `index` shows its objects free in the air: `fraction` of the frames,
/// spread evenly (frame i is free when ⌊(i + 1)·f⌋ > ⌊i·f⌋), so the first n frames hold
/// ⌊n·f⌋ free ones whatever n is.
pub fn is_free_frame(index: u64, fraction: f64) -> bool {
    ((index + 1) as f64 * fraction).floor() > (index as f64 * fraction).floor()
}

/// Why a frame was left out.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    /// The objects could not be settled on the table.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// No pose in the air kept the object inside the frame camera's view.
    #[error("object '{0}': no free pose inside the camera's view")]
    NoFreePose(String),
}

fn frame_seed(seed: u64, split: Split, index: u64) -> u64 {
    // SplitMix64 of (seed, split, index): independent streams per frame.
    let tag = match split {
        Split::Training => 0x7A1Au64,
        Split::Validation => 0x5A11u64,
        Split::Scene => 0x5CE4u64,
    };
    let mut z = seed ^ (tag << 48) ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl<'a> FrameGenerator<'a> {
    /// A generator for `scene` (built with every object of `scenario`), seeded.
    pub fn new(scenario: &'a Scenario, scene: Arc<Scene>, seed: u64) -> Self {
        let renderer = scene.renderer();
        FrameGenerator { scenario, scene, renderer, seed, free_fraction: 0.0 }
    }

    /// Puts `fraction` (0–1) of the training frames' objects free in the air, turned at random
    /// and inside the frame camera's view ([`free_pose`], as `eval --synthetic` shows them),
    /// instead of at rest on the table. Validation frames always rest on the table, so models
    /// trained with different fractions are measured on the same frames.
    pub fn with_free_fraction(mut self, fraction: f64) -> Self {
        self.free_fraction = fraction.clamp(0.0, 1.0);
        self
    }

    /// The scene's object names, in class order.
    pub fn classes(&self) -> Vec<String> {
        self.scene.objects().map(|o| o.name.clone()).collect()
    }

    /// Frames `indices` of `split`, in parallel; `on_frame` is called after each. A frame whose
    /// objects the simulation cannot settle is skipped and listed, never the end of the
    /// others. Stops early (returning what was rendered) when `stop` is set.
    pub fn frames(
        &self,
        split: Split,
        indices: std::ops::Range<u64>,
        stop: Option<&AtomicBool>,
        on_frame: &(dyn Fn() + Sync),
    ) -> RenderedFrames {
        let results = self.in_parallel(indices, stop, |sim, index| {
            let f = self.frame(sim, split, index);
            on_frame();
            f.map_err(|e| SkippedFrame { split, index, error: e.to_string() })
        });
        let mut out = RenderedFrames::default();
        for r in results {
            match r {
                Ok(f) => out.frames.push(f),
                Err(s) => out.skipped.push(s),
            }
        }
        out
    }

    /// Object `object` alone at rest on the table as a trial places it, in the scenario's own
    /// colours and lights with nothing randomised, one frame per camera a trial estimates from
    /// (the first `perception.cameras`, in order). Placement `index`'s pose is drawn from
    /// stream `index` × objects + `object` of [`Split::Scene`], which no training or validation
    /// frame draws from.
    pub fn scene_frames(&self, sim: &mut Sim, object: usize, index: u64) -> Result<Vec<LabelledFrame>, FrameError> {
        let stream = index * self.scene.spec.objects.len() as u64 + object as u64;
        let mut rng = ChaCha8Rng::seed_from_u64(frame_seed(self.seed, Split::Scene, stream));
        sim.reset();
        sim.park_objects_except(Some(object));
        let model = &self.scene.spec.objects[object].0;
        sim.set_object_pose(object, &table_pose(model, &self.scenario.placement, &mut rng));
        sim.forward();
        sim.settle(self.scenario.placement.settle_s, 2e-3)?;
        let class = (object + 1).min(255) as u8;
        Ok((0..self.cameras_used())
            .map(|c| {
                let frame = self.renderer.render_with(sim, &sim.camera(c), Outputs { rgb: true });
                let labels =
                    frame.seg.iter().map(|&id| if seg::object_index(id) == Some(object) { class } else { 0 }).collect();
                LabelledFrame {
                    width: frame.width,
                    height: frame.height,
                    rgb: frame.rgb.expect("RGB was asked for"),
                    labels,
                    placed: vec![class],
                }
            })
            .collect())
    }

    /// [`FrameGenerator::scene_frames`] of every object, `per_object` each, in parallel: per
    /// camera, the frames in (index, object) order, and the placements the simulation could
    /// not settle.
    pub fn scene_check_frames(
        &self,
        per_object: usize,
        stop: Option<&AtomicBool>,
    ) -> (Vec<Vec<LabelledFrame>>, Vec<SkippedFrame>) {
        let n_objects = self.scene.spec.objects.len() as u64;
        let results = self.in_parallel(0..per_object as u64 * n_objects, stop, |sim, stream| {
            let (index, object) = (stream / n_objects, (stream % n_objects) as usize);
            self.scene_frames(sim, object, index).map_err(|e| SkippedFrame {
                split: Split::Scene,
                index: stream,
                error: e.to_string(),
            })
        });
        let mut per_camera = vec![Vec::new(); self.cameras_used()];
        let mut skipped = Vec::new();
        for r in results {
            match r {
                Ok(frames) => frames.into_iter().zip(&mut per_camera).for_each(|(f, cam)| cam.push(f)),
                Err(s) => skipped.push(s),
            }
        }
        (per_camera, skipped)
    }

    /// The cameras a trial of the scenario estimates from.
    fn cameras_used(&self) -> usize {
        self.scenario.perception.cameras_used(self.scene.cameras().len())
    }

    /// `make` of each of `indices` in parallel, in index order, each given a simulation that
    /// rayon's jobs build once and reuse; those not begun when `stop` was set are left out.
    fn in_parallel<T: Send>(
        &self,
        indices: std::ops::Range<u64>,
        stop: Option<&AtomicBool>,
        make: impl Fn(&mut Sim, u64) -> T + Sync + Send,
    ) -> Vec<T> {
        let results: Vec<Option<T>> = indices
            .into_par_iter()
            .map_init(
                || Sim::new(self.scene.clone()),
                |sim, index| (!stop.is_some_and(|s| s.load(Ordering::Relaxed))).then(|| make(sim, index)),
            )
            .collect();
        results.into_iter().flatten().collect()
    }

    /// Frame `index` of `split`.
    pub fn frame(&self, sim: &mut Sim, split: Split, index: u64) -> Result<LabelledFrame, FrameError> {
        let mut rng = ChaCha8Rng::seed_from_u64(frame_seed(self.seed, split, index));
        let placement = &self.scenario.placement;
        sim.reset();
        sim.park_objects_except(None);
        let n_objects = self.scene.spec.objects.len();
        let shown = match rng.random_range(0.0..1.0) {
            p if p < 0.5 => 1,
            p if p < 0.8 => 2,
            _ => 3,
        }
        .min(n_objects);
        let mut chosen: Vec<usize> = (0..n_objects).collect();
        for i in 0..shown {
            let j = rng.random_range(i..n_objects);
            chosen.swap(i, j);
        }
        chosen.truncate(shown);
        let models: Vec<_> = chosen.iter().map(|&o| &self.scene.spec.objects[o].0).collect();
        let n_cameras = self.scene.cameras().len();
        let (camera_index, table_z) = if split == Split::Training && is_free_frame(index, self.free_fraction) {
            let camera_index = rng.random_range(0..n_cameras);
            let view = [sim.camera(camera_index)];
            for (&o, model) in chosen.iter().zip(&models) {
                let pose = free_pose(model, &view, FREE_MARGIN_PX, &mut rng)
                    .ok_or_else(|| FrameError::NoFreePose(model.name.clone()))?;
                sim.set_object_pose(o, &pose);
            }
            sim.forward();
            (camera_index, sim.table_top_z())
        } else {
            let poses = separated_table_poses(&models, placement, &mut rng);
            for (&o, pose) in chosen.iter().zip(&poses) {
                sim.set_object_pose(o, pose);
            }
            sim.forward();
            sim.settle(placement.settle_s.max(0.5), 2e-3)?;
            // The table top: the lowest point of a resting object.
            let table_z = chosen.iter().map(|&o| sim.object_min_z(o)).fold(f64::INFINITY, f64::min);
            (rng.random_range(0..n_cameras), table_z)
        };

        let camera = jittered_camera(&sim.camera(camera_index), &mut rng);
        let lighting = random_lighting(&mut rng);
        let table_colour = random_colour(&mut rng, 0.05, 0.95);
        let floor_colour = random_colour(&mut rng, 0.05, 0.95);
        let robot_look = RobotLook::random(&mut rng);
        let object_gain = random_colour(&mut rng, 0.8, 1.2);
        let colour = |v: &crate::sim::physics::Visual| -> [f32; 3] {
            match v.seg_id {
                seg::TABLE => table_colour,
                seg::FLOOR | seg::FIXTURE => floor_colour,
                // Not clipped here: a white object's vertex colours take the gain, and the
                // rasterizer clips the shaded colour.
                id if seg::object_index(id).is_some() => std::array::from_fn(|k| v.color[k] * object_gain[k]),
                _ => robot_look.colour(v.color),
            }
        };
        let distractors = random_distractors(&mut rng);
        let distractor_items: Vec<DrawItem<'_>> = distractors
            .iter()
            .map(|(mesh, half_height)| {
                let x = rng.random_range(placement.x[0] - 0.15..placement.x[1] + 0.15);
                let y = rng.random_range(placement.y[0] - 0.15..placement.y[1] + 0.15);
                let yaw =
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.random_range(0.0..std::f64::consts::TAU));
                DrawItem {
                    mesh,
                    world_from_local: Pose::from_parts(Translation3::new(x, y, table_z + half_height), yaw),
                    seg_id: seg::FIXTURE,
                    color: random_colour(&mut rng, 0.05, 0.95),
                }
            })
            .collect();
        let frame =
            self.renderer.render_styled(sim, &camera, &lighting, colour, &distractor_items, Outputs { rgb: true });
        let (w, h) = (frame.width, frame.height);
        let mut rgb = frame.rgb.expect("RGB was asked for");
        let mut labels: Vec<u8> =
            frame.seg.iter().map(|&id| seg::object_index(id).map_or(0, |i| (i + 1).min(255) as u8)).collect();
        paint_background(&mut rgb, &frame.seg, w, h, &mut rng);
        texture_table(&mut rgb, &frame.seg, w, h, &mut rng);
        if rng.random_bool(0.25) {
            occlude(&mut rgb, &mut labels, w, h, &mut rng);
        }
        let light = random_colour(&mut rng, 0.8, 1.2);
        for px in rgb.chunks_exact_mut(3) {
            for k in 0..3 {
                px[k] = (px[k] as f32 * light[k]).round().clamp(0.0, 255.0) as u8;
            }
        }
        if rng.random_bool(0.3) {
            box_blur(&mut rgb, w, h);
        }
        let sigma = rng.random_range(0.0..8.0f32);
        let normal = Normal::new(0.0f32, 1.0).expect("unit deviation");
        for v in rgb.iter_mut() {
            *v = (*v as f32 + sigma * normal.sample(&mut rng)).round().clamp(0.0, 255.0) as u8;
        }
        if rng.random_bool(0.3) {
            rgb = jpeg_round_trip(&rgb, w, h, rng.random_range(40..95));
        }
        let placed = chosen.iter().map(|&o| (o + 1).min(255) as u8).collect();
        Ok(LabelledFrame { width: w, height: h, rgb, labels, placed })
    }
}

/// How the robot is painted in one frame. Its own colours must be among the looks: a network
/// that has only seen a grey robot takes an orange arm for an orange object.
enum RobotLook {
    /// Its model's colours, each channel scaled.
    Own([f32; 3]),
    /// One grey, slightly tinted.
    Grey([f32; 3]),
    /// Two random colours: one for its light parts, one for its dark ones.
    Painted { light: [f32; 3], dark: [f32; 3] },
}

impl RobotLook {
    fn random(rng: &mut ChaCha8Rng) -> Self {
        match rng.random_range(0..3) {
            0 => RobotLook::Own(random_colour(rng, 0.8, 1.2)),
            1 => {
                let grey = rng.random_range(0.2..0.9);
                RobotLook::Grey(random_colour(rng, 0.9, 1.1).map(|t| (grey * t).min(1.0)))
            }
            _ => RobotLook::Painted { light: random_colour(rng, 0.05, 0.95), dark: random_colour(rng, 0.05, 0.95) },
        }
    }

    /// The colour of a robot visual whose model colour is `own`.
    fn colour(&self, own: [f32; 3]) -> [f32; 3] {
        match self {
            RobotLook::Own(gain) => std::array::from_fn(|k| (own[k] * gain[k]).min(1.0)),
            RobotLook::Grey(grey) => *grey,
            RobotLook::Painted { light, dark } => {
                let luminance = 0.299 * own[0] + 0.587 * own[1] + 0.114 * own[2];
                if luminance > 0.3 { *light } else { *dark }
            }
        }
    }
}

fn random_colour(rng: &mut ChaCha8Rng, lo: f32, hi: f32) -> [f32; 3] {
    std::array::from_fn(|_| rng.random_range(lo..hi))
}

/// The camera moved by about 1.5° and 1 cm: a rig that is not where its calibration says.
fn jittered_camera(camera: &Camera, rng: &mut ChaCha8Rng) -> Camera {
    let angle = Normal::new(0.0, 1.5f64.to_radians()).expect("positive");
    let shift = Normal::new(0.0, 0.01).expect("positive");
    let axis = Vector3::new(angle.sample(rng), angle.sample(rng), angle.sample(rng));
    let delta = Pose::from_parts(
        Translation3::new(shift.sample(rng), shift.sample(rng), shift.sample(rng)),
        UnitQuaternion::from_scaled_axis(axis),
    );
    Camera { camera_from_world: delta * camera.camera_from_world, ..camera.clone() }
}

fn random_lighting(rng: &mut ChaCha8Rng) -> Lighting {
    let n = rng.random_range(1..=3);
    let total = rng.random_range(0.4..0.9f32);
    let lights = (0..n)
        .map(|_| {
            let d = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), -rng.random_range(0.3..1.0));
            (d.normalize(), total / n as f32 * rng.random_range(0.5..1.5))
        })
        .collect();
    Lighting { ambient: rng.random_range(0.1..0.5), lights }
}

/// Up to four boxes, cylinders and spheres of 2–10 cm, with the height of their centre above
/// their base.
fn random_distractors(rng: &mut ChaCha8Rng) -> Vec<(RenderMesh, f64)> {
    let n = rng.random_range(0..=4);
    (0..n)
        .map(|_| {
            let (mesh, half) = match rng.random_range(0..3) {
                0 => {
                    let s = [rng.random_range(0.02..0.1), rng.random_range(0.02..0.1), rng.random_range(0.02..0.1)];
                    (shapes::cuboid(s), s[2] / 2.0)
                }
                1 => {
                    let (r, h) = (rng.random_range(0.01..0.05), rng.random_range(0.02..0.1));
                    (shapes::lathe(&[(0.0, -h / 2.0), (r, -h / 2.0), (r, h / 2.0), (0.0, h / 2.0)], 24), h / 2.0)
                }
                _ => {
                    let r: f64 = rng.random_range(0.01..0.05);
                    let profile: Vec<(f64, f64)> = (0..=12)
                        .map(|i| {
                            let a = std::f64::consts::PI * (i as f64 / 12.0 - 0.5);
                            (r * a.cos(), r * a.sin())
                        })
                        .collect();
                    (shapes::lathe(&profile, 24), r)
                }
            };
            (RenderMesh::from(&mesh), half)
        })
        .collect()
}

/// Where nothing was drawn: a gradient between two random colours, with coarse blotches.
fn paint_background(rgb: &mut [u8], ids: &[u16], w: usize, h: usize, rng: &mut ChaCha8Rng) {
    let (a, b) = (random_colour(rng, 0.0, 255.0), random_colour(rng, 0.0, 255.0));
    let angle = rng.random_range(0.0..std::f64::consts::TAU);
    let (dx, dy) = (angle.cos(), angle.sin());
    let noise = ValueNoise::new(rng, 12, 40.0);
    let span = (w as f64 * dx.abs() + h as f64 * dy.abs()).max(1.0);
    for y in 0..h {
        for x in 0..w {
            if ids[y * w + x] != seg::BACKGROUND {
                continue;
            }
            let t = (((x as f64 * dx + y as f64 * dy) / span).rem_euclid(1.0)) as f32;
            let n = noise.at(x as f64 / w as f64, y as f64 / h as f64);
            for k in 0..3 {
                let v = a[k] * (1.0 - t) + b[k] * t + n;
                rgb[3 * (y * w + x) + k] = v.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
}

/// The table's pixels modulated by stripes, a checkerboard or blotches (or left plain).
fn texture_table(rgb: &mut [u8], ids: &[u16], w: usize, h: usize, rng: &mut ChaCha8Rng) {
    let kind = rng.random_range(0..4);
    if kind == 0 {
        return;
    }
    let amplitude = rng.random_range(0.1..0.4f32);
    let period = rng.random_range(8.0..60.0f64);
    let angle = rng.random_range(0.0..std::f64::consts::PI);
    let (c, s) = (angle.cos(), angle.sin());
    let noise = ValueNoise::new(rng, 16, 1.0);
    for y in 0..h {
        for x in 0..w {
            if ids[y * w + x] != seg::TABLE {
                continue;
            }
            let (u, v) = ((x as f64 * c + y as f64 * s) / period, (-(x as f64) * s + y as f64 * c) / period);
            let m = match kind {
                1 => ((u * std::f64::consts::TAU).sin() * 0.5) as f32,
                2 => {
                    if (u.floor() as i64 + v.floor() as i64).rem_euclid(2) == 0 {
                        0.5
                    } else {
                        -0.5
                    }
                }
                _ => noise.at(x as f64 / w as f64, y as f64 / h as f64) - 0.5,
            };
            for k in 0..3 {
                let px = &mut rgb[3 * (y * w + x) + k];
                *px = (*px as f32 * (1.0 + amplitude * m)).round().clamp(0.0, 255.0) as u8;
            }
        }
    }
}

/// Coarse value noise: a random grid of `cells`² values in `0..amplitude`, bilinear.
struct ValueNoise {
    cells: usize,
    values: Vec<f32>,
}

impl ValueNoise {
    fn new(rng: &mut ChaCha8Rng, cells: usize, amplitude: f32) -> Self {
        let values = (0..(cells + 1) * (cells + 1)).map(|_| rng.random_range(0.0..amplitude)).collect();
        ValueNoise { cells, values }
    }

    /// The noise at (u, v) in 0..1.
    fn at(&self, u: f64, v: f64) -> f32 {
        let (gx, gy) = (u.clamp(0.0, 1.0) * self.cells as f64, v.clamp(0.0, 1.0) * self.cells as f64);
        let (x0, y0) = ((gx as usize).min(self.cells - 1), (gy as usize).min(self.cells - 1));
        let (tx, ty) = ((gx - x0 as f64) as f32, (gy - y0 as f64) as f32);
        let g = |x: usize, y: usize| self.values[y * (self.cells + 1) + x];
        let top = g(x0, y0) * (1.0 - tx) + g(x0 + 1, y0) * tx;
        let bottom = g(x0, y0 + 1) * (1.0 - tx) + g(x0 + 1, y0 + 1) * tx;
        top * (1.0 - ty) + bottom * ty
    }
}

/// A flat patch of random colour over part of an object: partial occlusion the network must
/// not fill in.
fn occlude(rgb: &mut [u8], labels: &mut [u8], w: usize, h: usize, rng: &mut ChaCha8Rng) {
    let object_pixels: Vec<usize> = (0..w * h).filter(|&i| labels[i] != 0).collect();
    if object_pixels.is_empty() {
        return;
    }
    let centre = object_pixels[rng.random_range(0..object_pixels.len())];
    let (cx, cy) = ((centre % w) as i64, (centre / w) as i64);
    let (hw, hh) = (rng.random_range(5..40i64), rng.random_range(5..40i64));
    let colour = random_colour(rng, 0.0, 255.0);
    for y in (cy - hh).max(0)..(cy + hh).min(h as i64) {
        for x in (cx - hw).max(0)..(cx + hw).min(w as i64) {
            let i = y as usize * w + x as usize;
            labels[i] = 0;
            for k in 0..3 {
                rgb[3 * i + k] = colour[k] as u8;
            }
        }
    }
}

/// A 3×3 box blur: a slightly defocused lens.
fn box_blur(rgb: &mut [u8], w: usize, h: usize) {
    let src = rgb.to_vec();
    for y in 0..h {
        for x in 0..w {
            for k in 0..3 {
                let (mut sum, mut n) = (0u32, 0u32);
                for yy in y.saturating_sub(1)..(y + 2).min(h) {
                    for xx in x.saturating_sub(1)..(x + 2).min(w) {
                        sum += src[3 * (yy * w + xx) + k] as u32;
                        n += 1;
                    }
                }
                rgb[3 * (y * w + x) + k] = ((sum + n / 2) / n) as u8;
            }
        }
    }
}

/// The image through a JPEG encoder at `quality` and back.
fn jpeg_round_trip(rgb: &[u8], w: usize, h: usize, quality: u8) -> Vec<u8> {
    let mut bytes = Vec::new();
    let encoder = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, quality);
    let ok = image::ImageEncoder::write_image(encoder, rgb, w as u32, h as u32, image::ExtendedColorType::Rgb8).is_ok();
    if !ok {
        return rgb.to_vec();
    }
    match image::load_from_memory_with_format(&bytes, image::ImageFormat::Jpeg) {
        Ok(img) => img.to_rgb8().into_raw(),
        Err(_) => rgb.to_vec(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn free_frames_are_the_asked_share_spread_evenly() {
        for (fraction, n) in [(0.2, 1500u64), (0.25, 1200), (1.0, 7), (0.0, 50)] {
            let free: Vec<u64> = (0..n).filter(|&i| is_free_frame(i, fraction)).collect();
            assert_eq!(free.len() as f64, (n as f64 * fraction).floor(), "{fraction} of {n}");
            // No stretch of resting frames longer than 1/f.
            if fraction > 0.0 {
                let gaps = free.windows(2).map(|w| w[1] - w[0]).max().unwrap_or(1);
                assert!(gaps as f64 <= (1.0 / fraction).ceil(), "{fraction}: gap {gaps}");
            }
        }
    }

    #[test]
    fn the_robot_is_drawn_in_its_own_colours_grey_and_painted() {
        let orange = [1.0, 0.45, 0.05];
        let black = [0.1, 0.1, 0.1];
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let looks: Vec<RobotLook> = (0..60).map(|_| RobotLook::random(&mut rng)).collect();
        let own = looks.iter().filter(|l| matches!(l, RobotLook::Own(_))).count();
        let grey = looks.iter().filter(|l| matches!(l, RobotLook::Grey(_))).count();
        assert!(own >= 10 && grey >= 10 && looks.len() - own - grey >= 10, "own {own}, grey {grey} of 60");
        for look in &looks {
            let (a, b) = (look.colour(orange), look.colour(black));
            match look {
                // An orange arm stays orange: red above green above blue.
                RobotLook::Own(_) => assert!(a[0] > a[1] && a[1] > a[2] && b.iter().all(|&v| v < 0.2)),
                RobotLook::Grey(g) => assert!(a == *g && b == *g),
                // Light and dark parts get colours of their own.
                RobotLook::Painted { light, dark } => assert!(a == *light && b == *dark),
            }
        }
    }
}
