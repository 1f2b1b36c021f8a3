//! A user's own segmentation network, exported to ONNX, run with `tract-onnx`.
//!
//! The contract (also in the README):
//! - **input**: one tensor, `float32 [1, 3, H, W]`, RGB in 0–1 (pixel / 255), planar; no mean
//!   or deviation is applied (put them in the graph). H × W is the frame averaged over
//!   `input_scale`² blocks and padded at the right and bottom with zeros up to the model's
//!   declared size (or, with dynamic H and W, to a multiple of `input_multiple`).
//! - **output**: the first output, `float32 [1, K + 1, h, w]`, per-class scores on a grid that
//!   divides the input evenly (h = H / s, w = W / s for an integer s); class 0 is the
//!   background, class k the k-th name of `grasp_testbed.classes`.
//! - **metadata** (ONNX `metadata_props`): `grasp_testbed.classes` (required: object names,
//!   comma-separated, in class order), `grasp_testbed.input_scale` (frame pixels per input
//!   pixel, default 1), `grasp_testbed.input_multiple` (default 8),
//!   `grasp_testbed.output` (`logits`, the default, or `probabilities`).

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use tract_onnx::prelude::*;

use super::learned::{ClassMapModel, ModelError};
use super::postprocess::ClassMaps;

/// The metadata key of the class names.
pub const CLASSES_KEY: &str = "grasp_testbed.classes";
/// The metadata key of the input's downsampling.
pub const INPUT_SCALE_KEY: &str = "grasp_testbed.input_scale";
/// The metadata key of the padding multiple for dynamic input sizes.
pub const INPUT_MULTIPLE_KEY: &str = "grasp_testbed.input_multiple";
/// The metadata key saying whether the output is `logits` or `probabilities`.
pub const OUTPUT_KEY: &str = "grasp_testbed.output";

type Plan = std::sync::Arc<TypedSimplePlan>;

/// An ONNX segmentation network.
pub struct OnnxModel {
    path: PathBuf,
    classes: Vec<String>,
    input_scale: usize,
    input_multiple: usize,
    probabilities: bool,
    /// The declared input size (width, height), when fixed.
    declared: Option<(usize, usize)>,
    inference: InferenceModel,
    /// Optimised plans per input size (frames of one scene share one).
    plans: Mutex<Vec<((usize, usize), Plan)>>,
}

impl std::fmt::Debug for OnnxModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxModel").field("path", &self.path).field("classes", &self.classes).finish_non_exhaustive()
    }
}

impl OnnxModel {
    /// Reads an ONNX file and checks it against the contract.
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        let corrupt = |detail: String| ModelError::Corrupt { path: path.to_path_buf(), detail };
        let bytes = std::fs::read(path)
            .map_err(|e| ModelError::Unreadable { path: path.to_path_buf(), detail: e.to_string() })?;
        let onnx = tract_onnx::onnx();
        let proto = onnx
            .proto_model_for_read(&mut bytes.as_slice())
            .map_err(|e| corrupt(format!("not an ONNX model ({e})")))?;
        let meta = |key: &str| proto.metadata_props.iter().find(|p| p.key == key).map(|p| p.value.trim().to_string());
        let classes: Vec<String> = meta(CLASSES_KEY)
            .ok_or_else(|| {
                corrupt(format!("has no metadata '{CLASSES_KEY}' (the object names, comma-separated, in class order)"))
            })?
            .split(',')
            .map(|c| c.trim().to_string())
            .filter(|c| !c.is_empty())
            .collect();
        if classes.is_empty() {
            return Err(corrupt(format!("metadata '{CLASSES_KEY}' names no class")));
        }
        let positive = |key: &str, default: usize| -> Result<usize, ModelError> {
            match meta(key) {
                None => Ok(default),
                Some(v) => v
                    .parse::<usize>()
                    .ok()
                    .filter(|&n| n > 0)
                    .ok_or_else(|| corrupt(format!("metadata '{key}' is '{v}'; it must be a positive integer"))),
            }
        };
        let input_scale = positive(INPUT_SCALE_KEY, 1)?;
        let input_multiple = positive(INPUT_MULTIPLE_KEY, 8)?;
        let probabilities = match meta(OUTPUT_KEY).as_deref() {
            None | Some("logits") => false,
            Some("probabilities") => true,
            Some(other) => {
                return Err(corrupt(format!("metadata '{OUTPUT_KEY}' is '{other}'; allowed: logits, probabilities")));
            }
        };
        let inference =
            onnx.model_for_proto_model(&proto).map_err(|e| corrupt(format!("tract cannot read the graph ({e})")))?;
        if inference.inputs.len() != 1 {
            return Err(corrupt(format!(
                "has {} inputs; the contract is one [1, 3, H, W] image",
                inference.inputs.len()
            )));
        }
        let fact = inference.input_fact(0).map_err(|e| corrupt(e.to_string()))?;
        let dims: Option<Vec<usize>> = fact.shape.as_concrete_finite().ok().flatten().map(|d| d.to_vec());
        let declared = match dims.as_deref() {
            Some([1, 3, h, w]) if *h > 0 && *w > 0 => Some((*w, *h)),
            Some(other) if other.iter().all(|&d| d > 0) => {
                return Err(corrupt(format!("its input has shape {other:?}; the contract is [1, 3, H, W]")));
            }
            _ => None,
        };
        Ok(OnnxModel {
            path: path.to_path_buf(),
            classes,
            input_scale,
            input_multiple,
            probabilities,
            declared,
            inference,
            plans: Mutex::new(Vec::new()),
        })
    }

    fn plan(&self, w: usize, h: usize) -> Result<Plan, ModelError> {
        let mut plans = self.plans.lock().expect("no panic holds the plan cache");
        if let Some((_, p)) = plans.iter().find(|(size, _)| *size == (w, h)) {
            return Ok(p.clone());
        }
        let plan = self
            .inference
            .clone()
            .with_input_fact(0, f32::fact([1, 3, h, w]).into())
            .and_then(|m| m.into_optimized())
            .and_then(|m| m.into_runnable())
            .map_err(|e| ModelError::Inference {
                path: self.path.clone(),
                detail: format!("for a [1, 3, {h}, {w}] input: {e}"),
            })?;
        plans.push(((w, h), plan.clone()));
        Ok(plan)
    }
}

impl ClassMapModel for OnnxModel {
    fn classes(&self) -> &[String] {
        &self.classes
    }

    fn path(&self) -> &Path {
        &self.path
    }

    fn class_maps(&self, rgb: &[u8], width: usize, height: usize) -> Result<ClassMaps, ModelError> {
        let fail = |detail: String| ModelError::Inference { path: self.path.clone(), detail };
        let (small, sw, sh) = super::learned::net::block_average(rgb, width, height, self.input_scale);
        let (iw, ih) = match self.declared {
            Some((w, h)) if w < sw || h < sh => {
                return Err(fail(format!(
                    "the model takes a {w}×{h} input, but a {width}×{height} frame at input_scale {} is {sw}×{sh}",
                    self.input_scale
                )));
            }
            Some(size) => size,
            None => (sw.next_multiple_of(self.input_multiple), sh.next_multiple_of(self.input_multiple)),
        };
        let mut input = vec![0f32; 3 * iw * ih];
        for y in 0..sh {
            for x in 0..sw {
                for k in 0..3 {
                    input[k * iw * ih + y * iw + x] = small[3 * (y * sw + x) + k] as f32 / 255.0;
                }
            }
        }
        let tensor = tract_ndarray::Array4::from_shape_vec((1, 3, ih, iw), input)
            .map_err(|e| fail(e.to_string()))?
            .into_tensor();
        let outputs = self.plan(iw, ih)?.run(tvec!(tensor.into())).map_err(|e| fail(e.to_string()))?;
        let out =
            outputs[0].to_plain_array_view::<f32>().map_err(|e| fail(format!("the output is not float32 ({e})")))?;
        let shape = out.shape().to_vec();
        let classes = self.classes.len() + 1;
        let [1, k, oh, ow] = shape[..] else {
            return Err(fail(format!("the output has shape {shape:?}; the contract is [1, {classes}, h, w]")));
        };
        if k != classes || ow == 0 || iw % ow != 0 || ih % oh != 0 || iw / ow != ih / oh {
            return Err(fail(format!(
                "the output has shape {shape:?}; the contract is [1, {classes}, h, w] with the {iw}×{ih} input an integer multiple of w×h"
            )));
        }
        let stride = iw / ow;
        let scale = self.input_scale * stride;
        let (cw, ch) = (width.div_ceil(scale).min(ow), height.div_ceil(scale).min(oh));
        let mut data = vec![0f32; classes * cw * ch];
        for y in 0..ch {
            for x in 0..cw {
                let scores: Vec<f32> = (0..classes).map(|c| out[[0, c, y, x]]).collect();
                let probs = if self.probabilities { scores } else { softmax(&scores) };
                for c in 0..classes {
                    data[c * cw * ch + y * cw + x] = probs[c];
                }
            }
        }
        Ok(ClassMaps { width: cw, height: ch, classes, data, scale: scale as f64, unconditioned_background: None })
    }
}

fn softmax(z: &[f32]) -> Vec<f32> {
    let max = z.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let e: Vec<f32> = z.iter().map(|v| (v - max).exp()).collect();
    let sum: f32 = e.iter().sum();
    e.iter().map(|v| v / sum).collect()
}
