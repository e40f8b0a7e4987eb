//! Linear HDR images: what the GPU's lighting pass and the CPU reference produce,
//! and what the error metrics compare.

use glam::Vec3;
use std::path::Path;

/// Linear RGB radiance, row-major, top row first.
#[derive(Clone, Debug, PartialEq)]
pub struct HdrImage {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<[f32; 3]>,
}

/// Why an HDR image could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum HdrError {
    #[error("cannot read {path}: {reason}")]
    Read { path: String, reason: String },
    #[error("cannot write {path}: {reason}")]
    Write { path: String, reason: String },
}

impl HdrImage {
    pub fn new(width: u32, height: u32) -> HdrImage {
        HdrImage {
            width,
            height,
            pixels: vec![[0.0; 3]; (width * height) as usize],
        }
    }

    pub fn get(&self, x: u32, y: u32) -> Vec3 {
        Vec3::from(self.pixels[(y * self.width + x) as usize])
    }

    /// From RGBA float texels (alpha dropped).
    pub fn from_rgba(width: u32, height: u32, rgba: &[[f32; 4]]) -> HdrImage {
        HdrImage {
            width,
            height,
            pixels: rgba.iter().map(|p| [p[0], p[1], p[2]]).collect(),
        }
    }

    /// Tonemapped (ACES) and sRGB-encoded exactly like the GPU's tonemap pass.
    pub fn to_display(&self, exposure: f32) -> image::RgbaImage {
        self.to_display_with(exposure, crate::shading::Tonemap::Aces)
    }

    /// [`HdrImage::to_display`] through `tonemap`.
    pub fn to_display_with(
        &self,
        exposure: f32,
        tonemap: crate::shading::Tonemap,
    ) -> image::RgbaImage {
        let mut out = image::RgbaImage::new(self.width, self.height);
        for (px, p) in out.pixels_mut().zip(&self.pixels) {
            let [r, g, b] = crate::shading::display_rgb8_with(Vec3::from(*p), exposure, tonemap);
            *px = image::Rgba([r, g, b, 255]);
        }
        out
    }

    /// Writes an OpenEXR file atomically.
    pub fn save_exr(&self, path: &Path) -> Result<(), HdrError> {
        let err = |reason: String| HdrError::Write {
            path: path.display().to_string(),
            reason,
        };
        let flat: Vec<f32> = self.pixels.iter().flat_map(|p| *p).collect();
        let img = image::Rgb32FImage::from_raw(self.width, self.height, flat)
            .ok_or_else(|| err("pixel count does not match the size".into()))?;
        let mut bytes = Vec::new();
        image::DynamicImage::ImageRgb32F(img)
            .write_to(
                &mut std::io::Cursor::new(&mut bytes),
                image::ImageFormat::OpenExr,
            )
            .map_err(|e| err(e.to_string()))?;
        crate::io::write_atomic(path, &bytes).map_err(|e| err(e.to_string()))
    }

    /// Reads an EXR (linear) or any 8-bit image (decoded from sRGB to linear).
    pub fn load(path: &Path) -> Result<HdrImage, HdrError> {
        let img = image::open(path).map_err(|e| HdrError::Read {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        let (width, height) = (img.width(), img.height());
        let pixels = match img {
            image::DynamicImage::ImageRgb32F(_) | image::DynamicImage::ImageRgba32F(_) => {
                img.to_rgb32f().pixels().map(|p| p.0).collect()
            }
            other => other
                .to_rgb8()
                .pixels()
                .map(|p| {
                    p.0.map(|c| crate::shading::srgb_to_linear(c as f32 / 255.0))
                })
                .collect(),
        };
        Ok(HdrImage {
            width,
            height,
            pixels,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exr_round_trip_is_exact() {
        let mut img = HdrImage::new(3, 2);
        img.pixels[4] = [1.5, 0.25, 1e3];
        let path = std::env::temp_dir().join(format!("lamplight-hdr-{}.exr", std::process::id()));
        img.save_exr(&path).unwrap();
        assert_eq!(HdrImage::load(&path).unwrap(), img);
        std::fs::remove_file(path).unwrap();
        assert!(HdrImage::load(Path::new("/nonexistent.exr")).is_err());
    }
}
