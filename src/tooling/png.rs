//! AO images to 16-bit grayscale PNG files, bent normals to 16-bit RGB ones, written atomically.

use crate::error::{Error, Result};
use std::path::Path;

/// Writes AO values (1 = unoccluded, row 0 at the top) as a 16-bit grayscale PNG, 65535 =
/// unoccluded, through a temporary file renamed into place: no half-written file is ever at
/// `out`.
pub fn write_ao(out: &Path, width: u32, height: u32, ao: &[f32]) -> Result<()> {
    let pixels: Vec<u16> = ao.iter().map(|a| unorm16(*a)).collect();
    let img = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(width, height, pixels);
    save(out, img, ao.len(), width, height)
}

/// Writes bent normals (world space, row 0 at the top) as a 16-bit RGB PNG, each channel
/// (b * 0.5 + 0.5) * 65535; a zero vector (a pixel that sees no geometry) as (0, 0, 0).
/// Written like [`write_ao`].
pub fn write_bent_normals(out: &Path, width: u32, height: u32, bent: &[[f32; 3]]) -> Result<()> {
    let pixels: Vec<u16> = bent
        .iter()
        .flat_map(|b| {
            let background = b.iter().all(|c| *c == 0.0);
            b.map(|c| {
                if background {
                    0
                } else {
                    unorm16(c * 0.5 + 0.5)
                }
            })
        })
        .collect();
    let img = image::ImageBuffer::<image::Rgb<u16>, _>::from_raw(width, height, pixels);
    save(out, img, bent.len(), width, height)
}

/// A value in [0, 1] (clamped) as a 16-bit channel.
fn unorm16(v: f32) -> u16 {
    (v.clamp(0.0, 1.0) * 65535.0).round() as u16
}

/// Saves `img` (None: `values` did not fill a `width` x `height` image) through a temporary
/// file renamed into place.
fn save<P: image::PixelWithColorType<Subpixel = u16>>(
    out: &Path,
    img: Option<image::ImageBuffer<P, Vec<u16>>>,
    values: usize,
    width: u32,
    height: u32,
) -> Result<()>
where
    [P::Subpixel]: image::EncodableLayout,
{
    let io = |message: String| Error::Io {
        path: out.display().to_string(),
        message,
    };
    let img = img.ok_or_else(|| io(format!("{values} values for a {width}x{height} image")))?;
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
