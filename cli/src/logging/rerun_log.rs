//! The rerun sink: a [`RerunLog`] per run, a [`TrialObserver`] per trial.
//!
//! Entity tree (`NNNN` = trial index, zero-padded):
//! - `trials/NNNN/cam1`, `cam2`: the true camera (Transform3D + Pinhole, OpenCV axes), with
//!   `rgb` (JPEG), `seg` (segmentation ids, see the root AnnotationContext), `mask` (the
//!   segmenter's output the estimator saw, noise included) and `depth` (mm);
//! - `trials/NNNN/object/truth` (green points, moving with the object), `object/estimate` (red
//!   points at the pose the grasp used);
//! - `trials/NNNN/robot/<body>`: each arm and hand link's visual primitives, moving over time;
//! - `trials/NNNN/tactile/pad_K` (6 × 14 pressure images, Pa), `tactile/total_pressure`,
//!   `fingers/command` (7 velocity commands, rad/s), `grip/force_n` (the regulator's per-finger
//!   target and the measured per-finger force, newton);
//! - `trials/NNNN/outcome`: the record as text;
//! - `summary/success_rate` (BarChart, objects in `summary/objects`), `summary/adds_vs_outcome`.
//!
//! Rerun's time is per thread, and each trial runs on one thread, so parallel trials log
//! without mixing their clocks.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Arc, Mutex};

use nalgebra::Point3;

use grasp_testbed::experiment::trial::{TrialObserver, TrialRecord};
use grasp_testbed::geometry::{Camera, Pose};
use grasp_testbed::grasp::trial::TraceStep;
use grasp_testbed::render::{Frame, seg};
use grasp_testbed::segmentation::Mask;
use grasp_testbed::sim::Physics;
use grasp_testbed::sim::physics::{Primitive, RobotLink};
use grasp_testbed::sim::tactile::{COLS, ROWS};

/// A rerun sink could not be opened or written.
#[derive(Debug, thiserror::Error)]
#[error("rerun: {0}")]
pub struct LogError(pub String);

/// rerun's default gRPC address of a local viewer.
const DEFAULT_VIEWER: &str = "rerun+http://127.0.0.1:9876/proxy";

/// Whether something listens at the viewer URL's host and port (2 s at most).
fn check_viewer(url: &str) -> Result<(), LogError> {
    use std::net::ToSocketAddrs;
    let rest = url.split_once("://").map_or(url, |(_, r)| r);
    let authority = rest.split('/').next().unwrap_or(rest);
    let address = if authority.contains(':') { authority.to_string() } else { format!("{authority}:9876") };
    let unreachable = |why: String| {
        LogError(format!(
            "no rerun viewer answers at {url} ({why}); start one with `rerun`, or record to a file with --rrd FILE"
        ))
    };
    let addrs: Vec<_> = address.to_socket_addrs().map_err(|e| unreachable(e.to_string()))?.collect();
    let timeout = std::time::Duration::from_secs(2);
    if addrs.iter().any(|a| std::net::TcpStream::connect_timeout(a, timeout).is_ok()) {
        Ok(())
    } else {
        Err(unreachable(format!("nothing listens at {address}")))
    }
}

/// Control steps between logged robot and tactile samples (2 ms steps: 50 Hz).
const STEP_STRIDE: usize = 10;

/// Totals across trials, for the summary views.
#[derive(Default)]
struct Totals {
    /// Per object: (trials, successes).
    per_object: BTreeMap<String, (usize, usize)>,
    /// (ADD-S / diameter, success) per finished trial with a pose.
    adds: Vec<(f64, bool)>,
}

/// Logging failures by kind: the first of each kind is reported, the rest only counted, so a
/// dead viewer or a full disk says so once instead of once per frame.
#[derive(Clone, Default)]
struct Warnings(Arc<Mutex<BTreeMap<&'static str, usize>>>);

impl Warnings {
    /// Notes the outcome of logging `what`.
    fn check<T, E: std::fmt::Display>(&self, what: &'static str, result: Result<T, E>) {
        if let Err(e) = result {
            let mut seen = self.0.lock().unwrap_or_else(|p| p.into_inner());
            let count = seen.entry(what).or_insert(0);
            if *count == 0 {
                eprintln!(
                    "warning: rerun: cannot log {what}: {e} (later failures of this kind are counted, not shown)"
                );
            }
            *count += 1;
        }
    }

    /// One line per kind of failure with its count, if any.
    fn summary(&self) -> Vec<String> {
        let seen = self.0.lock().unwrap_or_else(|p| p.into_inner());
        seen.iter().map(|(what, n)| format!("rerun: {n} failure(s) logging {what}")).collect()
    }
}

/// One run's rerun recording: to a file (`--rrd`) or a viewer (`--connect`).
#[derive(Clone)]
pub struct RerunLog {
    rec: rerun::RecordingStream,
    warnings: Warnings,
    totals: Arc<Mutex<Totals>>,
    objects: Vec<String>,
    /// Entity path prefix: empty, or `sweep/NN/` for a sweep's grid point.
    prefix: String,
}

impl RerunLog {
    /// Records to `path` (an `.rrd` file; open it with `rerun FILE.rrd`).
    pub fn save(path: &Path, objects: &[String]) -> Result<RerunLog, LogError> {
        let rec = rerun::RecordingStreamBuilder::new("grasp-testbed")
            .save(path)
            .map_err(|e| LogError(format!("{}: cannot write the recording: {e}", path.display())))?;
        Ok(Self::with(rec, objects))
    }

    /// Streams to a running viewer at `url` (default: rerun's local gRPC address). A viewer
    /// that does not answer is an error now, before any trial runs.
    pub fn connect(url: Option<&str>, objects: &[String]) -> Result<RerunLog, LogError> {
        check_viewer(url.unwrap_or(DEFAULT_VIEWER))?;
        let builder = rerun::RecordingStreamBuilder::new("grasp-testbed");
        let rec = match url {
            Some(u) => builder.connect_grpc_opts(u.to_string()),
            None => builder.connect_grpc(),
        }
        .map_err(|e| LogError(format!("cannot connect to a rerun viewer: {e}")))?;
        Ok(Self::with(rec, objects))
    }

    fn with(rec: rerun::RecordingStream, objects: &[String]) -> RerunLog {
        let log = RerunLog {
            rec,
            warnings: Warnings::default(),
            totals: Default::default(),
            objects: objects.to_vec(),
            prefix: String::new(),
        };
        log.log_context();
        log
    }

    /// Segmentation classes, axes and the object order of the bar chart (static).
    fn log_context(&self) {
        let rgba = |r, g, b| rerun::Rgba32::from_rgb(r, g, b);
        let mut classes: Vec<rerun::datatypes::ClassDescription> = vec![
            (seg::BACKGROUND, "background", rgba(0, 0, 0)).into(),
            (seg::TABLE, "table", rgba(160, 128, 96)).into(),
            (seg::FLOOR, "floor", rgba(90, 90, 90)).into(),
            (seg::FIXTURE, "fixture", rgba(120, 120, 140)).into(),
        ];
        for k in 0..(seg::OBJECT_FIRST - seg::ROBOT_FIRST) {
            let shade = 150u8.saturating_add((k as u8).wrapping_mul(7) % 100);
            classes.push((seg::ROBOT_FIRST + k, format!("robot link {k}").as_str(), rgba(shade, 90, 20)).into());
        }
        // One object per trial scene: always object instance 0.
        classes.push((seg::object_id(0), "object", rgba(40, 200, 90)).into());
        self.warnings.check("the scene context", self.rec.log_static("/", &rerun::AnnotationContext::new(classes)));
        self.warnings.check("the scene context", self.rec.log_static("/", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP()));
        self.warnings.check(
            "the scene context",
            self.rec.log_static(
                "summary/objects",
                &rerun::TextDocument::new(format!("bars, in order: {}", self.objects.join(", "))),
            ),
        );
    }

    /// The same recording for grid point `index` of a sweep: its trials and totals under
    /// `sweep/NN/` (its `key=value` label in `sweep/NN/point`), so points with the same trial
    /// indices do not overwrite each other.
    pub fn for_sweep_point(&self, index: usize, label: &str) -> RerunLog {
        let prefix = format!("sweep/{index:02}/");
        self.warnings.check(
            "sweep labels",
            self.rec.log_static(format!("{prefix}point"), &rerun::TextDocument::new(label.to_string())),
        );
        RerunLog { prefix, totals: Default::default(), ..self.clone() }
    }

    /// An observer logging trial `trial`.
    pub fn observer(&self, trial: usize) -> Box<dyn TrialObserver> {
        Box::new(TrialLogger {
            rec: self.rec.clone(),
            warnings: self.warnings.clone(),
            trial,
            prefix: format!("{}trials/{trial:04}", self.prefix),
            steps: 0,
            bodies: Vec::new(),
            series: Series::default(),
        })
    }

    /// Adds a finished trial to the summary views.
    pub fn finished(&self, record: &TrialRecord) {
        let mut t = self.totals.lock().unwrap_or_else(|p| p.into_inner());
        let e = t.per_object.entry(record.object.clone()).or_default();
        e.0 += 1;
        e.1 += record.success as usize;
        if let Some(a) = record.adds_over_diameter {
            t.adds.push((a, record.success));
        }
        let done: usize = t.per_object.values().map(|v| v.0).sum();
        let rates: Vec<f64> = self
            .objects
            .iter()
            .map(|o| t.per_object.get(o).map_or(0.0, |&(n, s)| s as f64 / n.max(1) as f64))
            .collect();
        self.rec.set_time_sequence("trials_done", done as i64);
        self.warnings.check(
            "summary views",
            self.rec.log(format!("{}summary/success_rate", self.prefix), &rerun::BarChart::new(rates)),
        );
        let points: Vec<[f32; 2]> = t.adds.iter().map(|&(a, s)| [a as f32, s as u8 as f32]).collect();
        let colors: Vec<rerun::Color> = t
            .adds
            .iter()
            .map(|&(_, s)| if s { rerun::Color::from_rgb(40, 200, 90) } else { rerun::Color::from_rgb(220, 50, 40) })
            .collect();
        self.warnings.check(
            "summary views",
            self.rec.log(
                format!("{}summary/adds_vs_outcome", self.prefix),
                &rerun::Points2D::new(points).with_colors(colors).with_radii([0.004]),
            ),
        );
        self.rec.reset_time();
    }

    /// Waits until everything logged is written; then each kind of logging failure seen, with
    /// its count (already reported once when it first happened).
    pub fn flush(&self) -> Result<Vec<String>, LogError> {
        self.rec.flush_blocking().map_err(|e| LogError(format!("cannot flush the recording: {e}")))?;
        Ok(self.warnings.summary())
    }
}

struct TrialLogger {
    rec: rerun::RecordingStream,
    warnings: Warnings,
    trial: usize,
    prefix: String,
    steps: usize,
    /// The robot's links, resolved once per trial, not per sample.
    bodies: Vec<RobotLink>,
    series: Series,
}

/// Time series gathered during a trial and sent as columns when it ends: one chunk per entity
/// instead of one log call per sample (thousands per trial).
#[derive(Default)]
struct Series {
    /// Sample times of the poses, seconds.
    pose_times: Vec<f64>,
    /// Per robot body (in `TrialLogger::bodies` order): translation and quaternion (xyzw) per
    /// pose sample.
    bodies: Vec<(Vec<[f32; 3]>, Vec<[f32; 4]>)>,
    /// The object's true pose per pose sample.
    object: (Vec<[f32; 3]>, Vec<[f32; 4]>),
    /// Sample times of the control steps, seconds.
    step_times: Vec<f64>,
    /// Per pad: 6 × 14 pressures per step sample.
    pads: Vec<Vec<Vec<f32>>>,
    total_pressure: Vec<f64>,
    finger_command: Vec<f64>,
    /// Per step sample: the grip's per-finger target and the measured per-finger force.
    grip: Vec<f64>,
}

fn parts(p: &Pose) -> ([f32; 3], [f32; 4]) {
    let t = p.translation.vector;
    let q = p.rotation;
    ([t.x as f32, t.y as f32, t.z as f32], [q.i as f32, q.j as f32, q.k as f32, q.w as f32])
}

fn transform(p: &Pose) -> rerun::Transform3D {
    let (t, q) = parts(p);
    rerun::Transform3D::from_translation_rotation(t, rerun::Quaternion::from_xyzw(q))
}

fn points(ps: &[Point3<f64>]) -> Vec<[f32; 3]> {
    ps.iter().map(|p| [p.x as f32, p.y as f32, p.z as f32]).collect()
}

impl TrialLogger {
    fn at(&self, world: &dyn Physics) {
        self.rec.set_time_sequence("trial", self.trial as i64);
        self.rec.set_duration_secs("sim_time", world.time());
    }

    fn path(&self, rest: &str) -> String {
        format!("{}/{rest}", self.prefix)
    }

    /// Each robot link's visual primitives in its own frame (static).
    fn log_robot_geometry(&mut self) {
        for link in &self.bodies {
            for v in &link.visuals {
                let c = v.rgba;
                let color = rerun::Color::from_unmultiplied_rgba(
                    (c[0] * 255.0) as u8,
                    (c[1] * 255.0) as u8,
                    (c[2] * 255.0) as u8,
                    (c[3] * 255.0) as u8,
                );
                let path = self.path(&format!("robot/{}/geom_{}", link.name, v.id));
                let placed = |shift: f64| transform(&(v.link_from_geom * nalgebra::Translation3::new(0.0, 0.0, shift)));
                let f = |x: f64| x as f32;
                let (logged, shift) = match v.shape {
                    Primitive::Box(h) => (
                        self.rec.log_static(
                            path.as_str(),
                            &rerun::Boxes3D::from_half_sizes([[f(h.x), f(h.y), f(h.z)]])
                                .with_colors([color])
                                .with_fill_mode(rerun::FillMode::Solid),
                        ),
                        0.0,
                    ),
                    // rerun's capsule starts at its origin and runs along +z; MuJoCo's is centred.
                    Primitive::Capsule(r, half) => (
                        self.rec.log_static(
                            path.as_str(),
                            &rerun::Capsules3D::from_lengths_and_radii([2.0 * f(half)], [f(r)]).with_colors([color]),
                        ),
                        -(f(half) as f64),
                    ),
                    Primitive::Cylinder(r, half) => (
                        self.rec.log_static(
                            path.as_str(),
                            &rerun::Cylinders3D::from_lengths_and_radii([2.0 * f(half)], [f(r)]).with_colors([color]),
                        ),
                        0.0,
                    ),
                    Primitive::Sphere(r) => (
                        self.rec.log_static(
                            path.as_str(),
                            &rerun::Ellipsoids3D::from_radii([f(r)])
                                .with_colors([color])
                                .with_fill_mode(rerun::FillMode::Solid),
                        ),
                        0.0,
                    ),
                };
                self.warnings
                    .check("robot geometry", logged.and_then(|_| self.rec.log_static(path.as_str(), &placed(shift))));
            }
        }
    }

    fn sample_poses(&mut self, world: &dyn Physics) {
        self.series.pose_times.push(world.time());
        self.series.bodies.resize_with(self.bodies.len(), Default::default);
        for (pose, series) in world.robot_link_poses().iter().zip(&mut self.series.bodies) {
            let (t, q) = parts(pose);
            series.0.push(t);
            series.1.push(q);
        }
        let (t, q) = parts(&world.object_pose(0));
        self.series.object.0.push(t);
        self.series.object.1.push(q);
    }

    /// Sends the gathered series, one chunk per entity.
    fn send_series(&mut self) -> Result<(), rerun::RecordingStreamError> {
        let s = std::mem::take(&mut self.series);
        let trial_col = |n: usize| rerun::TimeColumn::new_sequence("trial", std::iter::repeat_n(self.trial as i64, n));
        let poses = |times: &[f64]| {
            [rerun::TimeColumn::new_duration_secs("sim_time", times.iter().copied()), trial_col(times.len())]
        };
        let transforms = |(t, q): (Vec<[f32; 3]>, Vec<[f32; 4]>)| {
            rerun::Transform3D::update_fields()
                .with_many_translation(t)
                .with_many_quaternion(q.into_iter().map(rerun::Quaternion::from_xyzw))
                .columns_of_unit_batches()
        };
        for (link, series) in self.bodies.iter().zip(s.bodies) {
            self.rec.send_columns(
                self.path(&format!("robot/{}", link.name)),
                poses(&s.pose_times),
                transforms(series)?,
            )?;
        }
        self.rec.send_columns(self.path("object/truth"), poses(&s.pose_times), transforms(s.object)?)?;
        let n = s.step_times.len();
        if n == 0 {
            return Ok(());
        }
        let steps = || poses(&s.step_times);
        for (k, pad) in s.pads.into_iter().enumerate() {
            let format = rerun::ImageFormat::from_color_model(
                [COLS as u32, ROWS as u32],
                rerun::ColorModel::L,
                rerun::ChannelDatatype::F32,
            );
            let buffers: Vec<rerun::components::ImageBuffer> =
                pad.iter().map(|v| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>().into()).collect();
            let image = rerun::Image::update_fields()
                .with_many_buffer(buffers)
                .with_many_format(std::iter::repeat_n(format, n))
                .columns_of_unit_batches()?;
            self.rec.send_columns(self.path(&format!("tactile/pad_{k}")), steps(), image)?;
        }
        let total = rerun::Scalars::update_fields().with_scalars(s.total_pressure).columns_of_unit_batches()?;
        self.rec.send_columns(self.path("tactile/total_pressure"), steps(), total)?;
        let per_row = s.finger_command.len() / n;
        let command =
            rerun::Scalars::update_fields().with_scalars(s.finger_command).columns(std::iter::repeat_n(per_row, n))?;
        self.rec.send_columns(self.path("fingers/command"), steps(), command)?;
        let grip = rerun::Scalars::update_fields().with_scalars(s.grip).columns(std::iter::repeat_n(2, n))?;
        self.rec.send_columns(self.path("grip/force_n"), steps(), grip)?;
        Ok(())
    }
}

impl TrialObserver for TrialLogger {
    fn wants_rgb(&self) -> bool {
        true
    }

    fn begin(&mut self, _trial: usize, object: &str, world: &dyn Physics) {
        self.at(world);
        self.bodies = world.robot_links();
        self.log_robot_geometry();
        let model = &world.spec().objects[0].0;
        self.warnings.check(
            "object points",
            self.rec.log_static(
                self.path("object/truth/points"),
                &rerun::Points3D::new(points(&model.points))
                    .with_colors([rerun::Color::from_rgb(40, 200, 90)])
                    .with_radii([0.0015]),
            ),
        );
        self.warnings.check(
            "object points",
            self.rec.log_static(self.path("object/name"), &rerun::TextDocument::new(object.to_string())),
        );
    }

    fn camera(&mut self, world: &dyn Physics, index: usize, camera: &Camera, frame: &Frame, mask: Option<&Mask>) {
        self.at(world);
        let cam = self.path(&format!("cam{}", index + 1));
        let (w, h) = (frame.width as u32, frame.height as u32);
        self.warnings.check("cameras", self.rec.log(cam.as_str(), &transform(&camera.world_from_camera())));
        // rerun puts pixel centres at +0.5; OpenCV (ours) at integers.
        let pinhole = rerun::Pinhole::from_focal_length_and_resolution(
            [camera.fx() as f32, camera.fy() as f32],
            [w as f32, h as f32],
        )
        .with_principal_point([camera.cx() as f32 + 0.5, camera.cy() as f32 + 0.5])
        .with_image_plane_distance(0.1);
        self.warnings.check("cameras", self.rec.log(cam.as_str(), &pinhole));
        if let Some(rgb) = &frame.rgb {
            let mut jpeg = Vec::new();
            let encoded =
                jpeg_encoder::Encoder::new(&mut jpeg, 85).encode(rgb, w as u16, h as u16, jpeg_encoder::ColorType::Rgb);
            if encoded.is_ok() {
                self.warnings.check(
                    "camera images",
                    self.rec.log(
                        format!("{cam}/rgb"),
                        &rerun::EncodedImage::from_file_contents(jpeg).with_media_type("image/jpeg"),
                    ),
                );
            }
        }
        self.warnings.check(
            "camera images",
            self.rec.log(
                format!("{cam}/seg"),
                &rerun::SegmentationImage::new(
                    bytemuck_u16(&frame.seg),
                    rerun::ImageFormat::segmentation([w, h], rerun::ChannelDatatype::U16),
                ),
            ),
        );
        // What the estimator was given: the segmenter's mask (with its noise), as object ids.
        if let Some(m) = mask {
            let ids: Vec<u8> = m.data.iter().map(|&on| if on { seg::object_id(0) as u8 } else { 0 }).collect();
            self.warnings.check(
                "camera images",
                self.rec.log(
                    format!("{cam}/mask"),
                    &rerun::SegmentationImage::new(
                        ids,
                        rerun::ImageFormat::segmentation([w, h], rerun::ChannelDatatype::U8),
                    ),
                ),
            );
        }
        let depth_mm: Vec<u16> = frame.depth.iter().map(|&d| (d * 1000.0).round().clamp(0.0, 65535.0) as u16).collect();
        self.warnings.check(
            "camera images",
            self.rec.log(
                format!("{cam}/depth"),
                &rerun::DepthImage::new(
                    bytemuck_u16(&depth_mm),
                    rerun::ImageFormat::depth([w, h], rerun::ChannelDatatype::U16),
                )
                .with_meter(1000.0),
            ),
        );
    }

    fn poses(&mut self, world: &dyn Physics, _truth: &Pose, believed: Option<&Pose>) {
        self.at(world);
        self.sample_poses(world);
        if let Some(b) = believed {
            let model = &world.spec().objects[0].0;
            self.warnings.check("the estimate", self.rec.log(self.path("object/estimate"), &transform(b)));
            self.warnings.check(
                "the estimate",
                self.rec.log_static(
                    self.path("object/estimate/points"),
                    &rerun::Points3D::new(points(&model.points))
                        .with_colors([rerun::Color::from_rgb(220, 50, 40)])
                        .with_radii([0.0015]),
                ),
            );
        }
    }

    fn step(&mut self, world: &dyn Physics, step: &TraceStep) {
        self.steps += 1;
        if self.steps % STEP_STRIDE != 1 {
            return;
        }
        self.sample_poses(world);
        let s = &mut self.series;
        s.step_times.push(world.time());
        let tactile = world.tactile();
        s.pads.resize_with(tactile.pressure.len(), Vec::new);
        for (k, pad) in tactile.pressure.iter().enumerate() {
            s.pads[k].push(pad.iter().flatten().map(|&p| p as f32).collect());
        }
        s.total_pressure.push(step.total_pressure_pa);
        s.finger_command.extend(step.finger_command);
        s.grip.extend([step.grip_target_n, step.grip_measured_n]);
    }

    fn end(&mut self, record: &TrialRecord) {
        let sent = self.send_series();
        self.warnings.check("time series", sent);
        let text = format!(
            "# Trial {} — {}: {}\n\n- reason: {}\n- detail: {}\n- ADD-S / diameter: {}\n- estimate: {}\n- height gained: {:.3} m\n- pads in contact: {}\n- friction {:.2}, mass scale {:.2}\n",
            record.trial,
            record.object,
            if record.success { "success" } else { "failure" },
            record.reason.as_deref().unwrap_or("-"),
            record.detail.as_deref().unwrap_or("-"),
            record.adds_over_diameter.map_or("-".into(), |a| format!("{:.2} %", a * 100.0)),
            match (record.confidence, record.settled_on_table) {
                (None, _) => "-".to_string(),
                (Some(c), None) => format!("silhouette agreement {c:.3}"),
                (Some(c), Some(true)) => format!("silhouette agreement {c:.3}, settled on the table"),
                (Some(c), Some(false)) => format!("silhouette agreement {c:.3}, left as the silhouettes give it"),
            },
            record.height_gain_m,
            record.pads_in_contact,
            record.friction,
            record.mass_scale,
        );
        self.warnings.check("outcomes", self.rec.log(self.path("outcome"), &rerun::TextDocument::from_markdown(text)));
        self.rec.reset_time();
    }
}

fn bytemuck_u16(v: &[u16]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}
