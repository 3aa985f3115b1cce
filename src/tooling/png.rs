//! AO images to 16-bit grayscale PNG files, written atomically.

use crate::error::{Error, Result};
use std::path::Path;

/// Writes AO values (1 = unoccluded, row 0 at the top) as a 16-bit grayscale PNG, 65535 =
/// unoccluded, through a temporary file renamed into place: no half-written file is ever at
/// `out`.
pub fn write_ao(out: &Path, width: u32, height: u32, ao: &[f32]) -> Result<()> {
    let io = |message: String| Error::Io {
        path: out.display().to_string(),
        message,
    };
    let pixels: Vec<u16> = ao
        .iter()
        .map(|a| (a.clamp(0.0, 1.0) * 65535.0).round() as u16)
        .collect();
    let img = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(width, height, pixels)
        .ok_or_else(|| io(format!("{} values for a {width}x{height} image", ao.len())))?;
    let tmp = out.with_extension(format!("png.tmp{}", std::process::id()));
    let result = img
        .save_with_format(&tmp, image::ImageFormat::Png)
        .map_err(|e| e.to_string())
        .and_then(|_| std::fs::rename(&tmp, out).map_err(|e| e.to_string()));
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(io(e));
    }
    Ok(())
}
