//! Training the network: soft cross-entropy against each cell's class fractions, Adam,
//! photometric augmentation per batch, validation IoU per epoch, and a checkpoint after every
//! epoch from which training resumes exactly (weights, Adam's moments, the epoch's shuffle).
//!
//! The samples come from elsewhere (the experiment layer renders domain-randomised scenes);
//! here a sample is the network's view of a frame and its per-cell class fractions.

use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor, Var};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::net::{self, OUTPUT_STRIDE, SegNet};
use super::{CARD_FILE, FORMAT, LearnedModel, ModelCard, ModelError};

/// One training image as the network sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainSample {
    /// RGB8 at input resolution ([`net::block_average`] of the frame), row-major.
    pub small: Vec<u8>,
    /// Its width, pixels.
    pub width: usize,
    /// Its height, pixels.
    pub height: usize,
    /// Class fractions ×255 per output cell ([`net::cell_fractions`]), class-major, on the
    /// padded output grid.
    pub target: Vec<u8>,
    /// Further input planes after the colour (the crop refiner's hints), ×255, plane-major at
    /// input resolution; empty for a frame.
    pub extra: Vec<u8>,
}

impl TrainSample {
    /// The sample of a full-resolution frame and its per-pixel class labels.
    pub fn from_frame(rgb: &[u8], labels: &[u8], width: usize, height: usize, scale: usize, classes: usize) -> Self {
        let (small, sw, sh) = net::block_average(rgb, width, height, scale);
        let (gw, gh) = (
            sw.next_multiple_of(net::INPUT_MULTIPLE) / OUTPUT_STRIDE,
            sh.next_multiple_of(net::INPUT_MULTIPLE) / OUTPUT_STRIDE,
        );
        let target = net::cell_fractions(labels, width, height, classes, scale * OUTPUT_STRIDE, gw, gh);
        TrainSample { small, width: sw, height: sh, target, extra: Vec::new() }
    }

    /// Input planes: colour and [`TrainSample::extra`].
    pub fn planes(&self) -> usize {
        3 + self.extra.len() / (self.width * self.height).max(1)
    }
}

/// Settings of a training run.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrainConfig {
    /// Object names, in class order (class 0 is the background).
    pub classes: Vec<String>,
    /// The network's width.
    pub base_channels: usize,
    /// Input planes: 3 (colour) for a frame's network, [`super::refine::REFINER_INPUTS`] for
    /// the crop refiner (colour and hints).
    #[serde(default = "super::colour_planes")]
    pub input_channels: usize,
    /// Frame pixels per input pixel.
    pub input_scale: usize,
    /// The frame size (width, height).
    pub frame_size: [usize; 2],
    /// Epochs in all.
    pub epochs: usize,
    /// Images per step.
    pub batch: usize,
    /// Adam's step size at the start; it falls linearly to a tenth at the last epoch.
    pub learning_rate: f64,
    /// Side of the square training crops, input pixels (a multiple of 8; 0 trains on whole
    /// frames): a crop costs a fraction of a frame, and the network is fully convolutional.
    pub crop: usize,
    /// Seed of the initial weights, the shuffles and the augmentation.
    pub seed: u64,
}

/// What one epoch gave.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpochStats {
    /// 1-based.
    pub epoch: usize,
    /// Mean training loss.
    pub loss: f64,
    /// Validation IoU per object class on the output grid (class order).
    pub validation_iou: Vec<f64>,
    /// Seconds the epoch took (training and validation).
    pub seconds: f64,
}

/// Adam (Kingma and Ba 2015) with its moments kept, so a checkpoint resumes exactly.
#[derive(Debug)]
struct Adam {
    step: u64,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
}

const BETA1: f64 = 0.9;
const BETA2: f64 = 0.999;
const ADAM_EPS: f64 = 1e-8;

impl Adam {
    fn new(vars: &[Var]) -> candle_core::Result<Self> {
        let zeros = || vars.iter().map(|v| v.zeros_like()).collect::<candle_core::Result<Vec<_>>>();
        Ok(Adam { step: 0, m: zeros()?, v: zeros()? })
    }

    fn update(&mut self, vars: &[Var], grads: &[Option<Tensor>], lr: f64) -> candle_core::Result<()> {
        self.step += 1;
        let (c1, c2) = (1.0 - BETA1.powi(self.step as i32), 1.0 - BETA2.powi(self.step as i32));
        for (i, var) in vars.iter().enumerate() {
            let Some(g) = &grads[i] else { continue };
            // Detached: otherwise each moment keeps every earlier step's graph alive.
            self.m[i] = ((&self.m[i] * BETA1)? + (g * (1.0 - BETA1))?)?.detach();
            self.v[i] = ((&self.v[i] * BETA2)? + (g.sqr()? * (1.0 - BETA2))?)?.detach();
            let step = ((&self.m[i] / c1)? / ((&self.v[i] / c2)?.sqrt()? + ADAM_EPS)?)?;
            var.set(&var.as_tensor().sub(&(step * lr)?)?)?;
        }
        Ok(())
    }
}

/// A training run in progress.
#[derive(Debug)]
pub struct Trainer {
    /// Its settings.
    pub config: TrainConfig,
    net: SegNet,
    adam: Adam,
    /// Epochs done so far.
    pub history: Vec<EpochStats>,
}

/// The checkpoint's folder inside a model folder.
pub const CHECKPOINT_DIR: &str = "checkpoint";

fn train_err(path: &Path) -> impl Fn(candle_core::Error) -> ModelError + '_ {
    move |e| ModelError::Inference { path: path.to_path_buf(), detail: e.to_string() }
}

impl Trainer {
    /// A run from freshly initialised weights.
    pub fn new(config: TrainConfig) -> candle_core::Result<Self> {
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let net = SegNet::new(config.input_channels, config.base_channels, config.classes.len() + 1, &mut rng)?;
        let adam = Adam::new(net.vars())?;
        Ok(Trainer { config, net, adam, history: Vec::new() })
    }

    /// The run checkpointed in model folder `folder`, if there is one. Errors when the
    /// checkpoint is unreadable or was made with other settings than `config` (other than
    /// the epoch count, which may grow). A folder with a model but no checkpoint (a shipped
    /// model, whose Adam moments were left out) resumes when it has all of `config`'s
    /// epochs, so there is nothing to train (with fresh Adam moments); with fewer it is an
    /// error, not a fresh start over the finished files.
    pub fn resume(folder: &Path, config: &TrainConfig) -> Result<Option<Self>, ModelError> {
        let dir = folder.join(CHECKPOINT_DIR);
        let state_path = dir.join("state.json");
        if !state_path.exists() {
            return Self::finished(folder, config);
        }
        let text = std::fs::read_to_string(&state_path)
            .map_err(|e| ModelError::Unreadable { path: state_path.clone(), detail: e.to_string() })?;
        let state: Checkpoint = serde_json::from_str(&text)
            .map_err(|e| ModelError::Corrupt { path: state_path.clone(), detail: format!("not a checkpoint: {e}") })?;
        let same = TrainConfig { epochs: config.epochs, ..state.config.clone() };
        if &same != config {
            return Err(ModelError::Corrupt {
                path: state_path,
                detail: format!(
                    "the checkpoint was made with other settings ({:?}) than this run's ({config:?}); train into a new folder or pass the same settings",
                    state.config
                ),
            });
        }
        let model = LearnedModel::load(folder)?;
        let adam_path = dir.join("adam.safetensors");
        let moments = candle_core::safetensors::load(&adam_path, &Device::Cpu)
            .map_err(|e| ModelError::Corrupt { path: adam_path.clone(), detail: e.to_string() })?;
        let get = |name: String| {
            moments.get(&name).cloned().ok_or_else(|| ModelError::Corrupt {
                path: adam_path.clone(),
                detail: format!("has no tensor '{name}'"),
            })
        };
        let n = model.net().vars().len();
        let m = (0..n).map(|i| get(format!("m.{i}"))).collect::<Result<Vec<_>, _>>()?;
        let v = (0..n).map(|i| get(format!("v.{i}"))).collect::<Result<Vec<_>, _>>()?;
        let LearnedModel { net, .. } = model;
        Ok(Some(Trainer {
            config: config.clone(),
            net,
            adam: Adam { step: state.adam_step, m, v },
            history: state.history,
        }))
    }

    /// The model in `folder` without a checkpoint, as a run that has trained all of
    /// `config`'s epochs (`None` when the folder holds no model).
    fn finished(folder: &Path, config: &TrainConfig) -> Result<Option<Self>, ModelError> {
        let card_path = folder.join(CARD_FILE);
        if !card_path.exists() {
            return Ok(None);
        }
        let model = LearnedModel::load(folder)?;
        let c = &model.card;
        let history: Vec<EpochStats> =
            c.training.get("history").and_then(|h| serde_json::from_value(h.clone()).ok()).ok_or_else(|| {
                ModelError::Corrupt { path: card_path.clone(), detail: "has no training.history".into() }
            })?;
        let architecture = (&c.classes, c.base_channels, c.input_channels, c.input_scale, c.frame_size);
        let wanted =
            (&config.classes, config.base_channels, config.input_channels, config.input_scale, config.frame_size);
        if architecture != wanted {
            return Err(ModelError::Corrupt {
                path: card_path,
                detail: format!(
                    "holds a model of other settings (classes, base channels, input channels, input scale, frame size {architecture:?}) than this run's ({wanted:?}); train into a new folder"
                ),
            });
        }
        if history.len() < config.epochs {
            return Err(ModelError::Corrupt {
                path: card_path,
                detail: format!(
                    "holds a model of {} epochs and no {CHECKPOINT_DIR}/ to continue it to {}; ask for {} epochs to keep it as it is, or train into a new folder",
                    history.len(),
                    config.epochs,
                    history.len()
                ),
            });
        }
        let LearnedModel { net, .. } = model;
        let adam = Adam::new(net.vars()).map_err(train_err(folder))?;
        Ok(Some(Trainer { config: config.clone(), net, adam, history }))
    }

    /// The network being trained.
    pub fn net(&self) -> &SegNet {
        &self.net
    }

    /// The step size of epoch `epoch` (0-based).
    fn learning_rate(&self, epoch: usize) -> f64 {
        let t = epoch as f64 / (self.config.epochs.max(2) - 1) as f64;
        self.config.learning_rate * (1.0 - 0.9 * t.min(1.0))
    }

    /// Trains one more epoch over `samples`, calling `on_step(done, total, loss)` after each
    /// batch; then validates on `validation`. Returns the epoch's statistics (also kept in
    /// [`Trainer::history`]).
    pub fn train_epoch(
        &mut self,
        samples: &[TrainSample],
        validation: &[TrainSample],
        mut on_step: impl FnMut(usize, usize, f64),
    ) -> candle_core::Result<EpochStats> {
        let start = std::time::Instant::now();
        let epoch = self.history.len();
        if epoch == 0 && self.adam.step == 0 {
            self.net.start_from_prior(&weighted_prior(samples, self.config.classes.len() + 1))?;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(self.config.seed ^ (0x5E6_u64 << 32) ^ epoch as u64);
        let mut order: Vec<usize> = (0..samples.len()).collect();
        order.shuffle(&mut rng);
        let lr = self.learning_rate(epoch);
        let batches: Vec<&[usize]> = order.chunks(self.config.batch.max(1)).collect();
        let (mut total, mut count) = (0.0, 0usize);
        for (b, batch) in batches.iter().enumerate() {
            let chosen: Vec<&TrainSample> = batch.iter().map(|&i| &samples[i]).collect();
            let classes = self.config.classes.len() + 1;
            // Each half-batch draws its own augmentation from its own stream, so the split
            // across two threads is fixed and the result does not depend on the thread count.
            let seeds: [u64; 2] = [rng.random(), rng.random()];
            let half = chosen.len().div_ceil(2);
            let (first, second) = chosen.split_at(half);
            let net = &self.net;
            let crop = self.config.crop;
            let run = |part: &[&TrainSample], seed: u64| -> candle_core::Result<Option<(f64, Vec<Option<Tensor>>)>> {
                if part.is_empty() {
                    return Ok(None);
                }
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let (x, t) = batch_tensors(part, classes, Some((&mut rng, crop)))?;
                let loss = soft_cross_entropy(&net.forward(&x)?, &t)?;
                let grads = loss.backward()?;
                let g = net.vars().iter().map(|v| grads.get(v).cloned()).collect();
                Ok(Some((loss.to_scalar::<f32>()? as f64, g)))
            };
            let (a, c) = rayon::join(|| run(first, seeds[0]), || run(second, seeds[1]));
            let parts: Vec<(usize, (f64, Vec<Option<Tensor>>))> =
                [(first.len(), a?), (second.len(), c?)].into_iter().filter_map(|(n, r)| r.map(|r| (n, r))).collect();
            let n = chosen.len() as f64;
            let value = parts.iter().map(|(k, (l, _))| *k as f64 * l).sum::<f64>() / n;
            let mut grads: Vec<Option<Tensor>> = vec![None; self.net.vars().len()];
            for (k, (_, g)) in &parts {
                for (sum, gi) in grads.iter_mut().zip(g) {
                    let Some(gi) = gi else { continue };
                    let weighted = (gi * (*k as f64 / n))?;
                    *sum = Some(match sum.take() {
                        None => weighted,
                        Some(s) => (s + weighted)?,
                    });
                }
            }
            self.adam.update(self.net.vars(), &grads, lr)?;
            total += value * n;
            count += chosen.len();
            on_step(b + 1, batches.len(), value);
        }
        let validation_iou = self.validate(validation)?;
        let stats = EpochStats {
            epoch: epoch + 1,
            loss: total / count.max(1) as f64,
            validation_iou,
            seconds: start.elapsed().as_secs_f64(),
        };
        self.history.push(stats.clone());
        Ok(stats)
    }

    /// IoU per object class on the output grid, over `samples` (a cell is a class's where
    /// it holds more than half of it; the network's cell is its most probable class).
    pub fn validate(&self, samples: &[TrainSample]) -> candle_core::Result<Vec<f64>> {
        grid_iou(&self.net, samples, self.config.classes.len() + 1)
    }

    /// The model card of the network as it is now, with `training` notes.
    pub fn card(&self, training: serde_json::Value) -> ModelCard {
        ModelCard {
            format: FORMAT,
            classes: self.config.classes.clone(),
            base_channels: self.config.base_channels,
            input_channels: self.config.input_channels,
            input_scale: self.config.input_scale,
            frame_size: self.config.frame_size,
            training,
        }
    }

    /// Writes the model (card with `training` notes, weights) and the checkpoint into
    /// `folder`.
    pub fn save(&self, folder: &Path, training: serde_json::Value) -> Result<(), ModelError> {
        LearnedModel::save(&self.card(training), &self.net, folder)?;
        let dir = folder.join(CHECKPOINT_DIR);
        std::fs::create_dir_all(&dir)
            .map_err(|e| ModelError::Unreadable { path: dir.clone(), detail: e.to_string() })?;
        let adam_path = dir.join("adam.safetensors");
        let mut moments = std::collections::HashMap::new();
        for (i, (m, v)) in self.adam.m.iter().zip(&self.adam.v).enumerate() {
            moments.insert(format!("m.{i}"), m.clone());
            moments.insert(format!("v.{i}"), v.clone());
        }
        candle_core::safetensors::save(&moments, &adam_path).map_err(train_err(&adam_path))?;
        let state =
            Checkpoint { config: self.config.clone(), adam_step: self.adam.step, history: self.history.clone() };
        let state_path: PathBuf = dir.join("state.json");
        std::fs::write(&state_path, serde_json::to_string_pretty(&state).expect("a checkpoint serialises"))
            .map_err(|e| ModelError::Unreadable { path: state_path, detail: e.to_string() })
    }
}

#[derive(serde::Serialize, serde::Deserialize)]
struct Checkpoint {
    config: TrainConfig,
    adam_step: u64,
    history: Vec<EpochStats>,
}

/// How much more a cell counts in the loss for each part of it that is object: objects are a
/// few per cent of a frame, and without the weight the network first learns to see none.
const OBJECT_WEIGHT: f64 = 4.0;

/// The loss weight of a cell whose background fraction is `background` (×255, as targets
/// hold it): the same weight [`soft_cross_entropy`] gives it.
fn cell_weight(background: u8) -> f64 {
    1.0 + OBJECT_WEIGHT * (1.0 - background as f64 / 255.0)
}

/// The soft cross-entropy −Σ t·log softmax(z), each cell weighted by 1 + [`OBJECT_WEIGHT`] ×
/// its object fraction, averaged over cells.
fn soft_cross_entropy(logits: &Tensor, target: &Tensor) -> candle_core::Result<Tensor> {
    let log_p = candle_nn::ops::log_softmax(logits, 1)?;
    let (b, _, h, w) = logits.dims4()?;
    let background = target.narrow(1, 0, 1)?;
    let weight = background.affine(-OBJECT_WEIGHT, 1.0 + OBJECT_WEIGHT)?;
    (log_p * target)?.broadcast_mul(&weight)?.sum_all()?.affine(-1.0 / (b * h * w) as f64, 0.0)
}

/// Input `[b, planes, h, w]` and target `[b, classes, h/2, w/2]` tensors of `samples`. With
/// `augment` (a stream and a crop side), each is cropped ([`TrainConfig::crop`]) and
/// changed photometrically (a colour gain per channel, contrast, brightness, noise), and
/// mirrored half the time.
fn batch_tensors(
    samples: &[&TrainSample],
    classes: usize,
    mut augment: Option<(&mut ChaCha8Rng, usize)>,
) -> candle_core::Result<(Tensor, Tensor)> {
    let mut inputs = Vec::new();
    let mut targets = Vec::new();
    let (mut out_w, mut out_h) = (0, 0);
    let planes = samples.first().map_or(3, |s| s.planes());
    for s in samples {
        let mut small = s.small.clone();
        if let Some((rng, _)) = augment.as_mut() {
            photometric(&mut small, rng);
        }
        let (mut x, pw, ph) = net::normalise(&small, s.width, s.height);
        for plane in s.extra.chunks_exact(s.width * s.height) {
            x.extend(net::normalise_plane(plane, s.width, s.height));
        }
        let (gw, gh) = (pw / OUTPUT_STRIDE, ph / OUTPUT_STRIDE);
        let (mut x, mut t, mut w, mut h) = (x, s.target.clone(), pw, ph);
        if let Some((rng, crop)) = augment.as_mut() {
            let c = (*crop).min(pw).min(ph) / net::INPUT_MULTIPLE * net::INPUT_MULTIPLE;
            if c > 0 && *crop > 0 {
                let (ox, oy) = crop_origin(pw, ph, c, rng);
                x = crop_planes(&x, pw, ph, planes, ox, oy, c);
                t = crop_planes(&t, gw, gh, classes, ox / OUTPUT_STRIDE, oy / OUTPUT_STRIDE, c / OUTPUT_STRIDE);
                (w, h) = (c, c);
            }
            if rng.random_bool(0.5) {
                mirror(&mut x, w, planes * h);
                mirror(&mut t, w / OUTPUT_STRIDE, classes * h / OUTPUT_STRIDE);
            }
        }
        (out_w, out_h) = (w, h);
        inputs.extend(x);
        targets.extend(t.iter().map(|&v| v as f32 / 255.0));
    }
    let b = samples.len();
    let x = Tensor::from_vec(inputs, (b, planes, out_h, out_w), &Device::Cpu)?;
    let t = Tensor::from_vec(targets, (b, classes, out_h / OUTPUT_STRIDE, out_w / OUTPUT_STRIDE), &Device::Cpu)?;
    // Fractions rounded to 1/255 may not sum to one.
    let t = t.broadcast_div(&t.sum_keepdim(1)?.maximum(1e-6)?)?;
    Ok((x.to_dtype(DType::F32)?, t))
}

/// The top-left input pixel (even, so cells align) of a `c`-pixel crop, uniformly
/// anywhere: crops centred on objects would teach the network that objects are more common
/// than whole frames show them, and it would then see them everywhere.
fn crop_origin(pw: usize, ph: usize, c: usize, rng: &mut ChaCha8Rng) -> (usize, usize) {
    (rng.random_range(0..=(pw - c)) & !1, rng.random_range(0..=(ph - c)) & !1)
}

/// The `c`×`c` window at (ox, oy) of `planes` planes of `w`×`h` values.
fn crop_planes<T: Copy>(data: &[T], w: usize, h: usize, planes: usize, ox: usize, oy: usize, c: usize) -> Vec<T> {
    let mut out = Vec::with_capacity(planes * c * c);
    for p in 0..planes {
        for y in oy..oy + c {
            let row = p * w * h + y * w;
            out.extend_from_slice(&data[row + ox..row + ox + c]);
        }
    }
    out
}

/// Mirrors `rows` rows of `width` values left to right.
fn mirror<T>(data: &mut [T], width: usize, rows: usize) {
    for row in data.chunks_exact_mut(width).take(rows) {
        row.reverse();
    }
}

/// Colour gains, contrast, brightness and noise, drawn from `rng`.
fn photometric(rgb: &mut [u8], rng: &mut ChaCha8Rng) {
    let gains: [f32; 3] = std::array::from_fn(|_| rng.random_range(0.85..1.15));
    let contrast: f32 = rng.random_range(0.7..1.3);
    let brightness: f32 = rng.random_range(-25.0..25.0);
    let sigma: f32 = rng.random_range(0.0..4.0);
    let normal = rand_distr::Normal::new(0.0f32, 1.0).expect("unit deviation");
    for px in rgb.chunks_exact_mut(3) {
        for k in 0..3 {
            let noise = sigma * rand_distr::Distribution::sample(&normal, rng);
            let v = (px[k] as f32 - 128.0) * contrast * gains[k] + 128.0 + brightness + noise;
            px[k] = v.round().clamp(0.0, 255.0) as u8;
        }
    }
}

/// IoU per object class of `net` on `samples`' output grids.
pub fn grid_iou(net: &SegNet, samples: &[TrainSample], classes: usize) -> candle_core::Result<Vec<f64>> {
    let mut inter = vec![0u64; classes];
    let mut union = vec![0u64; classes];
    for chunk in samples.chunks(8) {
        let (x, t) = batch_tensors(&chunk.iter().collect::<Vec<_>>(), classes, None)?;
        let predicted = net.forward(&x)?.argmax(1)?.flatten_all()?.to_vec1::<u32>()?;
        let truth = t.argmax(1)?.flatten_all()?.to_vec1::<u32>()?;
        for (&p, &g) in predicted.iter().zip(&truth) {
            for c in 1..classes as u32 {
                let (a, b) = (p == c, g == c);
                inter[c as usize] += (a && b) as u64;
                union[c as usize] += (a || b) as u64;
            }
        }
    }
    Ok((1..classes).map(|c| if union[c] == 0 { f64::NAN } else { inter[c] as f64 / union[c] as f64 }).collect())
}

/// Mean soft cross-entropy of `net` on `samples` (no augmentation).
pub fn mean_loss(net: &SegNet, samples: &[TrainSample], classes: usize) -> candle_core::Result<f64> {
    let mut total = 0.0;
    for chunk in samples.chunks(8) {
        let (x, t) = batch_tensors(&chunk.iter().collect::<Vec<_>>(), classes, None)?;
        total += soft_cross_entropy(&net.forward(&x)?, &t)?.to_scalar::<f32>()? as f64 * chunk.len() as f64;
    }
    Ok(total / samples.len().max(1) as f64)
}

/// Per class, the loss-weighted fraction of all cells of `set`: the best constant
/// prediction under the training loss.
pub fn weighted_prior(set: &[TrainSample], classes: usize) -> Vec<f64> {
    let mut f = vec![0f64; classes];
    for s in set {
        let n = s.target.len() / classes;
        for i in 0..n {
            let w = cell_weight(s.target[i]);
            for (c, fc) in f.iter_mut().enumerate() {
                *fc += w * s.target[c * n + i] as f64 / 255.0;
            }
        }
    }
    let total: f64 = f.iter().sum();
    f.iter().map(|v| v / total.max(1e-12)).collect()
}

/// The training loss on `samples` of the best constant predictor for `reference`
/// ([`weighted_prior`]). A network that learned anything beats it.
pub fn constant_predictor_loss(reference: &[TrainSample], samples: &[TrainSample], classes: usize) -> f64 {
    let prior = weighted_prior(reference, classes);
    let (mut total, mut cells) = (0.0, 0usize);
    for s in samples {
        let n = s.target.len() / classes;
        cells += n;
        for i in 0..n {
            let w = cell_weight(s.target[i]);
            let sum: f64 = (0..classes).map(|c| s.target[c * n + i] as f64).sum::<f64>().max(1e-9);
            for (c, p) in prior.iter().enumerate() {
                let t = s.target[c * n + i] as f64 / sum;
                if t > 0.0 {
                    total -= w * t * p.max(1e-12).ln();
                }
            }
        }
    }
    total / cells.max(1) as f64
}
