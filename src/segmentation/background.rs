//! Background subtraction: the object is whatever differs from a known image of the empty
//! scene, the classic front end of a fixed-camera cell. It sees only RGB.

use super::components::largest_component;
use super::mask::Mask;
use super::{Detection, FrameInput, InstanceResult, SegmentationError, Segmenter};

/// Thresholds the per-pixel RGB difference to each camera's image of the empty scene and keeps
/// the largest connected blob as object instance 0 (it cannot tell instances apart).
#[derive(Clone, Debug, PartialEq)]
pub struct BackgroundDifference {
    /// RGB8 of the empty scene per camera (scene order), `width * height * 3` bytes each.
    pub backgrounds: Vec<Vec<u8>>,
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Smallest largest-channel difference that counts as foreground, 0–255.
    pub threshold: u8,
}

impl BackgroundDifference {
    /// Foreground pixels of `rgb` against `background`.
    pub fn foreground(&self, rgb: &[u8], background: &[u8]) -> Mask {
        let data = rgb
            .chunks_exact(3)
            .zip(background.chunks_exact(3))
            .map(|(p, b)| (0..3).map(|c| p[c].abs_diff(b[c])).max().unwrap_or(0) >= self.threshold)
            .collect();
        Mask { width: self.width, height: self.height, data }
    }
}

impl Segmenter for BackgroundDifference {
    fn name(&self) -> &str {
        "background_difference"
    }

    fn segment(
        &self,
        frame: &FrameInput<'_>,
        instances: usize,
        _rng: &mut rand_chacha::ChaCha8Rng,
    ) -> Result<Vec<InstanceResult>, SegmentationError> {
        let rgb = frame.rgb_checked()?;
        let background = self.backgrounds.get(frame.camera).ok_or(SegmentationError::MissingChannel {
            channel: "background (no image of this camera's empty scene)",
        })?;
        if (frame.width, frame.height) != (self.width, self.height) || background.len() != rgb.len() {
            return Err(SegmentationError::SizeMismatch {
                what: "background",
                len: background.len() / 3,
                width: frame.width,
                height: frame.height,
            });
        }
        let foreground = self.foreground(rgb, background);
        let changed = foreground.area();
        let blob = largest_component(&foreground).filter(|b| b.area() > 0);
        let mut out: Vec<InstanceResult> = (0..instances)
            .map(|i| {
                Err(SegmentationError::NotVisible {
                    object_id: crate::render::seg::object_id(i),
                    erased_by_noise: false,
                })
            })
            .collect();
        if let (Some(first), Some(blob)) = (out.first_mut(), blob) {
            // The share of changed pixels the blob explains: 1 when nothing else moved.
            let score = blob.area() as f64 / changed.max(1) as f64;
            *first = Ok(Detection { mask: blob, score });
        }
        Ok(out)
    }
}
