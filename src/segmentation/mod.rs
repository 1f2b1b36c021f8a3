//! Segmentation front end: from rendered segmentation ids to the binary silhouette and shape
//! signature the pose estimator consumes.
//!
//! Entry points:
//! - [`Segmenter`]: the front-end interface (a camera frame → one [`Mask`] per object instance,
//!   with a score). [`GroundTruthSegmenter`] is the renderer's ground truth, optionally
//!   degraded by a [`NoiseModel`]; [`BackgroundDifference`] ([`background`]) thresholds RGB
//!   against a known empty scene; a learned front end implements the same trait.
//! - [`Mask`] ([`mask`]): binary mask with area, centroid, bounding box, disk erosion/dilation
//!   and IoU.
//! - [`components()`] and [`largest_component`] ([`mod@components`]): 8-connected labelling.
//! - [`outer_contour`] and [`polar_signature`] ([`contour`]): Suzuki–Abe outer border following
//!   (OpenCV `findContours`, `RETR_EXTERNAL`, `CHAIN_APPROX_NONE`) and the polar shape
//!   signature r(φ).
//! - [`NoiseModel`] ([`noise`]): controlled segmentation errors, to study how segmentation
//!   quality moves pose accuracy.
//!
//! Conventions: masks are row-major (pixel (x, y) at `y * width + x`), x right, y down, pixel
//! centres at integer coordinates (OpenCV).

pub mod background;
pub mod components;
pub mod contour;
mod distance;
pub mod learned;
pub mod mask;
pub mod noise;
pub mod onnx;
pub mod postprocess;

pub use background::BackgroundDifference;
pub use components::{Component, Labeling, components, label_components, largest_component};
pub use contour::{outer_contour, polar_signature};
pub use mask::Mask;
pub use noise::NoiseModel;

/// Errors of the segmentation front end.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SegmentationError {
    /// The object has no pixel in the mask.
    #[error("object {object_id} is not visible: {}", not_visible_reason(.erased_by_noise))]
    NotVisible {
        /// The segmentation id asked for.
        object_id: u16,
        /// True when the object had pixels but the noise model removed them all.
        erased_by_noise: bool,
    },
    /// The frame lacks a channel the segmenter needs.
    #[error("the frame has no {channel} image, which this segmenter needs")]
    MissingChannel {
        /// `rgb`, `depth` or `ids`.
        channel: &'static str,
    },
    /// A segmentation model found no pixel of the object's class.
    #[error("the segmenter finds no pixel of '{class}' in the image")]
    NotFound {
        /// The object's name.
        class: String,
    },
    /// A segmentation model could not run on the frame.
    #[error("{detail}")]
    ModelFailed {
        /// The model's error, naming its file.
        detail: String,
    },
    /// A pixel buffer whose length is not `width * height`.
    #[error("{what} has {len} pixels but the image is {width}×{height}; the length must be width × height")]
    SizeMismatch {
        /// Which buffer ("labels", "mask data", "other mask").
        what: &'static str,
        /// Its length.
        len: usize,
        /// Expected width.
        width: usize,
        /// Expected height.
        height: usize,
    },
}

fn not_visible_reason(erased_by_noise: &bool) -> &'static str {
    if *erased_by_noise {
        "the segmentation noise model removed every pixel of its mask (reduce erosion)"
    } else {
        "no pixel of the segmentation image has its id"
    }
}

/// A camera frame as a segmenter sees it: RGB as a real camera gives it, and the renderer's
/// depth and id images for segmenters that use ground truth. Row-major, `width * height`
/// pixels (RGB: 3 bytes each).
#[derive(Clone, Copy, Debug)]
pub struct FrameInput<'a> {
    /// Which camera of the scene took it (scene order).
    pub camera: usize,
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// RGB8.
    pub rgb: Option<&'a [u8]>,
    /// Depth along the optical axis, metres (0: nothing).
    pub depth: Option<&'a [f32]>,
    /// Segmentation ids ([`crate::render::seg`]).
    pub ids: Option<&'a [u16]>,
    /// The scene's instances the frame is known to show, when only some are in view (`None`:
    /// any of them), as BOP's localisation task tells a method which objects an image shows.
    /// A class-map segmenter conditions its maps on these.
    pub shown: Option<&'a [usize]>,
}

impl<'a> FrameInput<'a> {
    /// Every channel of a frame rendered by camera `camera`.
    pub fn from_frame(frame: &'a crate::render::Frame, camera: usize) -> Self {
        FrameInput {
            camera,
            width: frame.width,
            height: frame.height,
            rgb: frame.rgb.as_deref(),
            depth: Some(&frame.depth),
            ids: Some(&frame.seg),
            shown: None,
        }
    }

    /// The RGB image, checked for size.
    pub fn rgb_checked(&self) -> Result<&'a [u8], SegmentationError> {
        let rgb = self.rgb.ok_or(SegmentationError::MissingChannel { channel: "rgb" })?;
        if rgb.len() != 3 * self.width * self.height {
            return Err(SegmentationError::SizeMismatch {
                what: "rgb (bytes / 3)",
                len: rgb.len() / 3,
                width: self.width,
                height: self.height,
            });
        }
        Ok(rgb)
    }
}

/// One object instance a segmenter found.
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    /// Its silhouette.
    pub mask: Mask,
    /// How sure the segmenter is, 0–1.
    pub score: f64,
}

/// What a segmenter says of one instance: found, or why not.
pub type InstanceResult = Result<Detection, SegmentationError>;

/// The front-end interface: from a camera frame to one mask per object instance.
pub trait Segmenter: Send + Sync {
    /// A short name for records (`ground_truth`, `background_difference`).
    fn name(&self) -> &str;

    /// Whether it reads the RGB image (a frame without one costs less to render).
    fn needs_rgb(&self) -> bool {
        true
    }

    /// The masks of object instances `0..instances` (scenario order) in `frame`, each found
    /// or not with the reason.
    ///
    /// Errors when the frame lacks a channel the segmenter needs or has the wrong size.
    fn segment(
        &self,
        frame: &FrameInput<'_>,
        instances: usize,
        rng: &mut rand_chacha::ChaCha8Rng,
    ) -> Result<Vec<InstanceResult>, SegmentationError>;
}

/// The renderer's ground-truth segmentation, degraded by `noise` (none by default).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GroundTruthSegmenter {
    /// Errors applied to the ground-truth mask.
    pub noise: NoiseModel,
}

impl GroundTruthSegmenter {
    /// The mask of `object_id` in `labels` (row-major, `width * height` ids), with noise.
    ///
    /// Errors when `labels` does not have `width * height` entries, or when the resulting mask
    /// is empty (the object is not visible).
    pub fn mask_of(
        &self,
        labels: &[u16],
        width: usize,
        height: usize,
        object_id: u16,
        rng: &mut rand_chacha::ChaCha8Rng,
    ) -> Result<Mask, SegmentationError> {
        let truth = Mask::from_labels(labels, width, height, object_id)?;
        if truth.area() == 0 {
            return Err(SegmentationError::NotVisible { object_id, erased_by_noise: false });
        }
        let noisy = self.noise.apply(&truth, rng);
        if noisy.area() == 0 {
            return Err(SegmentationError::NotVisible { object_id, erased_by_noise: true });
        }
        Ok(noisy)
    }
}

impl Segmenter for GroundTruthSegmenter {
    fn name(&self) -> &str {
        "ground_truth"
    }

    fn needs_rgb(&self) -> bool {
        false
    }

    fn segment(
        &self,
        frame: &FrameInput<'_>,
        instances: usize,
        rng: &mut rand_chacha::ChaCha8Rng,
    ) -> Result<Vec<InstanceResult>, SegmentationError> {
        let ids = frame.ids.ok_or(SegmentationError::MissingChannel { channel: "ids" })?;
        if ids.len() != frame.width * frame.height {
            return Err(SegmentationError::SizeMismatch {
                what: "labels",
                len: ids.len(),
                width: frame.width,
                height: frame.height,
            });
        }
        Ok((0..instances)
            .map(|i| {
                let id = crate::render::seg::object_id(i);
                self.mask_of(ids, frame.width, frame.height, id, rng).map(|mask| Detection { mask, score: 1.0 })
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn labels_with_box(w: usize, h: usize, id: u16) -> Vec<u16> {
        (0..w * h).map(|i| if (10..30).contains(&(i % w)) && (5..25).contains(&(i / w)) { id } else { 1 }).collect()
    }

    #[test]
    fn ground_truth_is_the_label_mask() {
        let labels = labels_with_box(40, 30, 100);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let m = GroundTruthSegmenter::default().mask_of(&labels, 40, 30, 100, &mut rng).unwrap();
        assert_eq!(m.area(), 400);
        assert_eq!(m.bbox(), Some((10, 5, 29, 24)));
    }

    #[test]
    fn absent_object_is_not_visible() {
        let labels = labels_with_box(40, 30, 100);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let e = GroundTruthSegmenter::default().mask_of(&labels, 40, 30, 101, &mut rng).unwrap_err();
        assert_eq!(e, SegmentationError::NotVisible { object_id: 101, erased_by_noise: false });
        assert!(e.to_string().contains("not visible"), "{e}");
    }

    #[test]
    fn noise_that_erases_everything_is_reported() {
        let labels = labels_with_box(40, 30, 100);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let seg = GroundTruthSegmenter { noise: NoiseModel { erode_dilate_px: -15, ..NoiseModel::perfect() } };
        let e = seg.mask_of(&labels, 40, 30, 100, &mut rng).unwrap_err();
        assert_eq!(e, SegmentationError::NotVisible { object_id: 100, erased_by_noise: true });
    }

    #[test]
    fn wrong_size_is_an_error() {
        let labels = labels_with_box(40, 30, 100);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let e = GroundTruthSegmenter::default().mask_of(&labels, 41, 30, 100, &mut rng).unwrap_err();
        assert_eq!(e, SegmentationError::SizeMismatch { what: "labels", len: 1200, width: 41, height: 30 });
        assert!(e.to_string().contains("1200 pixels"), "{e}");
    }
}
