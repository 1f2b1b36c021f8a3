//! Image files: RGB PNG, 16-bit depth PNG in millimetres (BOP), 8-bit masks.

use std::path::Path;

use super::raster::Frame;

/// Errors writing or reading images.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {reason}")]
pub struct ImageError {
    /// The file.
    pub path: String,
    /// What went wrong.
    pub reason: String,
}

fn err(path: &Path, e: impl std::fmt::Display) -> ImageError {
    ImageError { path: path.display().to_string(), reason: e.to_string() }
}

/// Writes the RGB image of a frame.
pub fn write_rgb(frame: &Frame, path: &Path) -> Result<(), ImageError> {
    let rgb = frame.rgb.as_ref().ok_or_else(|| err(path, "the frame was rendered without RGB"))?;
    image::save_buffer(path, rgb, frame.width as u32, frame.height as u32, image::ColorType::Rgb8)
        .map_err(|e| err(path, e))
}

/// Depth in millimetres as u16, saturating (0 = no data), as BOP's `depth/` with `depth_scale` 1.
pub fn depth_mm(frame: &Frame) -> Vec<u16> {
    frame.depth.iter().map(|&d| (d as f64 * 1000.0).round().clamp(0.0, 65535.0) as u16).collect()
}

/// Writes depth as a 16-bit PNG in millimetres.
pub fn write_depth_mm(frame: &Frame, path: &Path) -> Result<(), ImageError> {
    let img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(
        frame.width as u32,
        frame.height as u32,
        depth_mm(frame),
    )
    .ok_or_else(|| err(path, "frame size mismatch"))?;
    img.save(path).map_err(|e| err(path, e))
}

/// Writes a binary mask as an 8-bit PNG (255 inside).
pub fn write_mask(mask: &[bool], width: usize, height: usize, path: &Path) -> Result<(), ImageError> {
    let bytes: Vec<u8> = mask.iter().map(|&m| if m { 255 } else { 0 }).collect();
    image::save_buffer(path, &bytes, width as u32, height as u32, image::ColorType::L8).map_err(|e| err(path, e))
}

/// Reads a mask PNG: any non-zero pixel is inside. Returns (mask, width, height).
pub fn read_mask(path: &Path) -> Result<(Vec<bool>, usize, usize), ImageError> {
    let img = image::open(path).map_err(|e| err(path, e))?.to_luma8();
    let (w, h) = img.dimensions();
    Ok((img.into_raw().into_iter().map(|v| v > 0).collect(), w as usize, h as usize))
}

/// Reads an RGB image (PNG or JPEG, as BOP datasets hold them) as RGB8.
pub fn read_rgb(path: &Path) -> Result<(Vec<u8>, usize, usize), ImageError> {
    let img = image::open(path).map_err(|e| err(path, e))?.to_rgb8();
    let (w, h) = img.dimensions();
    Ok((img.into_raw(), w as usize, h as usize))
}

/// Reads a 16-bit depth PNG (raw values).
pub fn read_depth_raw(path: &Path) -> Result<(Vec<u16>, usize, usize), ImageError> {
    let img = image::open(path).map_err(|e| err(path, e))?.to_luma16();
    let (w, h) = img.dimensions();
    Ok((img.into_raw(), w as usize, h as usize))
}
