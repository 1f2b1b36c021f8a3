//! The learned segmenter: a small convolutional network, trained on the testbed's own
//! domain-randomised renders ([`train`]), that finds each object class in an RGB frame.
//!
//! A model is a folder: `model.json` (the [`ModelCard`]: classes, architecture, how it was
//! trained and what it scored) and `weights.safetensors`. [`LearnedModel::load`] reads it;
//! [`ClassMapSegmenter`] turns any [`ClassMapModel`] (this network, or a user's ONNX network,
//! [`super::onnx`]) into a [`super::Segmenter`] through the shared post-processing.

pub mod net;
pub mod refine;
pub mod train;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use candle_core::{Device, Tensor};

use super::postprocess::{ClassMaps, CropRefiner, RefineParams, class_mask};
use super::{Detection, FrameInput, InstanceResult, SegmentationError, Segmenter};
pub use net::SegNet;

/// The model card's file name inside a model folder.
pub const CARD_FILE: &str = "model.json";
/// The weights' file name inside a model folder.
pub const WEIGHTS_FILE: &str = "weights.safetensors";
/// The model format this build reads and writes.
pub const FORMAT: u32 = 1;

/// Input planes of a network that sees colour only (cards and checkpoints from before the
/// crop refiner have no `input_channels`).
pub fn colour_planes() -> usize {
    3
}

/// What a model folder says of itself.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelCard {
    /// [`FORMAT`].
    pub format: u32,
    /// Object names, in class order; class 0 is the background and is not listed.
    pub classes: Vec<String>,
    /// Channels of the first layer (the network's width).
    pub base_channels: usize,
    /// Input planes: 3 (colour) for a frame's network, [`refine::REFINER_INPUTS`] for a crop
    /// refiner (colour and the coarse maps' hints, [`refine`]).
    #[serde(default = "colour_planes")]
    pub input_channels: usize,
    /// Frame pixels per input pixel along each side.
    pub input_scale: usize,
    /// Frame size the network was trained on (width, height).
    pub frame_size: [usize; 2],
    /// How it was trained and what it scored; free-form for people.
    #[serde(default)]
    pub training: serde_json::Value,
}

impl ModelCard {
    /// Reads and checks the card of model folder `folder`; errors name `model.json`.
    pub fn read(folder: &Path) -> Result<Self, ModelError> {
        let card_path = folder.join(CARD_FILE);
        let text = std::fs::read_to_string(&card_path)
            .map_err(|e| ModelError::Unreadable { path: card_path.clone(), detail: e.to_string() })?;
        let card: ModelCard = serde_json::from_str(&text).map_err(|e| ModelError::Corrupt {
            path: card_path.clone(),
            detail: format!("not a model card ({e}); expected the `model.json` that `grasp-testbed train-seg` writes"),
        })?;
        if card.format != FORMAT {
            return Err(ModelError::Corrupt {
                path: card_path,
                detail: format!("format {} is not the format {FORMAT} this build reads", card.format),
            });
        }
        if card.classes.is_empty() || card.base_channels == 0 || card.input_scale == 0 || card.input_channels == 0 {
            return Err(ModelError::Corrupt {
                path: card_path,
                detail: "classes must be non-empty and base_channels, input_channels, input_scale positive".into(),
            });
        }
        Ok(card)
    }
}

/// Errors loading or running a segmentation model. Each names the file.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A file of the model cannot be read.
    #[error("segmentation model {}: cannot read: {detail}", path.display())]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// Why.
        detail: String,
    },
    /// A file is not what it should be.
    #[error("segmentation model {}: {detail}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong and what was expected.
        detail: String,
    },
    /// The model knows other objects than the scene's.
    #[error(
        "segmentation model {}: trained for [{}], which does not include object '{missing}'; retrain with `grasp-testbed train-seg` on this scenario",
        path.display(), known.join(", ")
    )]
    UnknownObject {
        /// The model card or ONNX file.
        path: PathBuf,
        /// The object asked for.
        missing: String,
        /// The model's classes.
        known: Vec<String>,
    },
    /// Inference failed.
    #[error("segmentation model {}: inference failed: {detail}", path.display())]
    Inference {
        /// The model.
        path: PathBuf,
        /// The engine's message.
        detail: String,
    },
}

/// Anything that gives per-class probability maps of an RGB frame.
pub trait ClassMapModel: Send + Sync {
    /// Object names in class order (class `i + 1`; class 0 is the background).
    fn classes(&self) -> &[String];
    /// The model's file, for messages.
    fn path(&self) -> &Path;
    /// Class probabilities of a `width`×`height` RGB8 frame.
    fn class_maps(&self, rgb: &[u8], width: usize, height: usize) -> Result<ClassMaps, ModelError>;

    /// The crop refiner that sharpens each class's mask, if the model has one.
    fn refiner(&self) -> Option<&dyn CropRefiner> {
        None
    }

    /// The class of object `name`, or an error naming the model's classes.
    fn class_of(&self, name: &str) -> Result<usize, ModelError> {
        self.classes().iter().position(|c| c == name).map(|i| i + 1).ok_or_else(|| ModelError::UnknownObject {
            path: self.path().to_path_buf(),
            missing: name.to_string(),
            known: self.classes().to_vec(),
        })
    }
}

/// A trained network, ready for inference.
#[derive(Debug)]
pub struct LearnedModel {
    /// Its card.
    pub card: ModelCard,
    net: SegNet,
    folder: PathBuf,
    /// Its crop refiner ([`refine::REFINER_DIR`] inside the folder), if it has one.
    refiner: Option<Box<LearnedModel>>,
}

impl LearnedModel {
    /// Reads a model folder (or its `model.json`).
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        let folder =
            if path.is_dir() { path.to_path_buf() } else { path.parent().unwrap_or(Path::new(".")).to_path_buf() };
        let card = ModelCard::read(&folder)?;
        let weights_path = folder.join(WEIGHTS_FILE);
        let bytes = std::fs::read(&weights_path)
            .map_err(|e| ModelError::Unreadable { path: weights_path.clone(), detail: e.to_string() })?;
        let tensors = candle_core::safetensors::load_buffer(&bytes, &Device::Cpu).map_err(|e| ModelError::Corrupt {
            path: weights_path.clone(),
            detail: format!("not a safetensors file ({e})"),
        })?;
        let net = SegNet::from_tensors(card.input_channels, card.base_channels, card.classes.len() + 1, &tensors)
            .map_err(|detail| ModelError::Corrupt {
                path: weights_path.clone(),
                detail: format!(
                    "{detail} (model.json says {} input channels, {} base channels, {} classes)",
                    card.input_channels,
                    card.base_channels,
                    card.classes.len()
                ),
            })?;
        let refiner_folder = folder.join(refine::REFINER_DIR);
        let refiner = match refiner_folder.join(CARD_FILE).exists() {
            true => {
                let refiner = LearnedModel::load(&refiner_folder)?;
                refiner.check_refiner()?;
                Some(Box::new(refiner))
            }
            false => None,
        };
        Ok(LearnedModel { card, net, folder, refiner })
    }

    /// Writes the card and weights into `folder`.
    pub fn save(card: &ModelCard, net: &SegNet, folder: &Path) -> Result<(), ModelError> {
        std::fs::create_dir_all(folder)
            .map_err(|e| ModelError::Unreadable { path: folder.to_path_buf(), detail: e.to_string() })?;
        let weights = folder.join(WEIGHTS_FILE);
        let tensors: std::collections::HashMap<String, Tensor> = net.named_tensors().into_iter().collect();
        candle_core::safetensors::save(&tensors, &weights)
            .map_err(|e| ModelError::Unreadable { path: weights.clone(), detail: e.to_string() })?;
        let card_path = folder.join(CARD_FILE);
        let text = serde_json::to_string_pretty(card).expect("a card serialises");
        std::fs::write(&card_path, text + "\n")
            .map_err(|e| ModelError::Unreadable { path: card_path, detail: e.to_string() })
    }

    /// The network.
    pub fn net(&self) -> &SegNet {
        &self.net
    }
}

/// Softmax probabilities of logits `[1, classes, h, w]`, cropped to the cells that cover a
/// `width`×`height` frame at `scale` frame pixels per cell.
pub fn maps_from_logits(logits: &Tensor, width: usize, height: usize, scale: usize) -> candle_core::Result<ClassMaps> {
    let probs = candle_nn::ops::softmax(logits, 1)?.squeeze(0)?;
    let (classes, h, w) = probs.dims3()?;
    let (cw, ch) = (width.div_ceil(scale).min(w), height.div_ceil(scale).min(h));
    let data = probs.narrow(1, 0, ch)?.narrow(2, 0, cw)?.contiguous()?.flatten_all()?.to_vec1::<f32>()?;
    Ok(ClassMaps { width: cw, height: ch, classes, data, scale: scale as f64, unconditioned_background: None })
}

impl ClassMapModel for LearnedModel {
    fn classes(&self) -> &[String] {
        &self.card.classes
    }

    fn path(&self) -> &Path {
        &self.folder
    }

    fn refiner(&self) -> Option<&dyn CropRefiner> {
        self.refiner.as_deref().map(|r| r as &dyn CropRefiner)
    }

    fn class_maps(&self, rgb: &[u8], width: usize, height: usize) -> Result<ClassMaps, ModelError> {
        if self.card.input_channels != colour_planes() {
            return Err(ModelError::Corrupt {
                path: self.folder.join(CARD_FILE),
                detail: format!(
                    "a network of {} input channels is not a frame's segmenter (3, colour); is this a crop refiner's folder?",
                    self.card.input_channels
                ),
            });
        }
        let fail = |e: candle_core::Error| ModelError::Inference { path: self.folder.clone(), detail: e.to_string() };
        let scale = self.card.input_scale;
        let (input, iw, ih) = net::network_input(rgb, width, height, scale);
        let x = Tensor::from_vec(input, (1, 3, ih, iw), &Device::Cpu).map_err(fail)?;
        let logits = self.net.forward(&x).map_err(fail)?;
        maps_from_logits(&logits, width, height, scale * net::OUTPUT_STRIDE).map_err(fail)
    }
}

/// A segmenter from any class-map model: instance `i` of the scene is the model's class for
/// the `i`-th object name it was built with, and the maps are conditioned on those classes,
/// or on the instances the frame shows where it says ([`FrameInput::shown`],
/// [`ClassMaps::given_present`]).
pub struct ClassMapSegmenter {
    model: Arc<dyn ClassMapModel>,
    instance_classes: Vec<usize>,
    name: &'static str,
    /// Boundary refinement.
    pub refine: RefineParams,
}

impl ClassMapSegmenter {
    /// A segmenter for a scene whose instances are `objects` (scenario order); errors when the
    /// model does not know one of them.
    pub fn new(model: Arc<dyn ClassMapModel>, objects: &[&str], name: &'static str) -> Result<Self, ModelError> {
        let instance_classes = objects.iter().map(|o| model.class_of(o)).collect::<Result<_, _>>()?;
        Ok(ClassMapSegmenter { model, instance_classes, name, refine: RefineParams::default() })
    }
}

impl Segmenter for ClassMapSegmenter {
    fn name(&self) -> &str {
        self.name
    }

    fn segment(
        &self,
        frame: &FrameInput<'_>,
        instances: usize,
        _rng: &mut rand_chacha::ChaCha8Rng,
    ) -> Result<Vec<InstanceResult>, SegmentationError> {
        let rgb = frame.rgb_checked()?;
        let maps = self
            .model
            .class_maps(rgb, frame.width, frame.height)
            .map_err(|e| SegmentationError::ModelFailed { detail: e.to_string() })?;
        let present: Vec<usize> = match frame.shown {
            Some(shown) => shown.iter().filter_map(|&i| self.instance_classes.get(i).copied()).collect(),
            None => self.instance_classes.clone(),
        };
        let maps = maps.given_present(&present);
        Ok((0..instances)
            .map(|i| {
                let class = *self.instance_classes.get(i).ok_or(SegmentationError::NotVisible {
                    object_id: crate::render::seg::object_id(i),
                    erased_by_noise: false,
                })?;
                class_mask(&maps, class, rgb, frame.width, frame.height, &self.refine, self.model.refiner())
                    .map_err(|detail| SegmentationError::ModelFailed { detail })?
                    .map(|found| Detection { mask: found.mask, score: found.score })
                    .ok_or(SegmentationError::NotFound { class: self.model.classes()[class - 1].clone() })
            })
            .collect())
    }
}
