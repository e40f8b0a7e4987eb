//! Image error metrics: how far a rendered image is from a reference.
//!
//! Each metric works in one stated domain:
//!
//! | metric | domain | identical images | unit |
//! | --- | --- | --- | --- |
//! | [`flip`] | display: both images through [`HdrImage::to_display`] at the same exposure (LDR-ꟻLIP) | 0 | ꟻLIP error, 0..1 per pixel |
//! | [`psnr`] | display: the same 8-bit sRGB images, all three channels | +∞ dB | dB, peak 255 |
//! | [`relmse`] | linear HDR radiance, before exposure and tonemapping | 0 | `mean((t - r)² / (r² + ε))`, ε = [`RELMSE_EPSILON`] |
//! | [`mae`] | one-channel (grey) values as stored, e.g. ambient occlusion 0..1 | 0 | `mean(abs(t - r))` |
//!
//! ꟻLIP is computed by NVIDIA's reference implementation (the `nv-flip` crate, the bindings
//! wgpu's own tests use) at [`FLIP_PIXELS_PER_DEGREE`], its default viewing condition (a 0.7 m
//! viewing distance from a 24" 4K monitor). Its statistics here are over pixels, unweighted:
//! `p50` and `p95` are nearest-rank percentiles of the per-pixel error map.
//!
//! [`flip_display`] and [`psnr_display`] take 8-bit display images directly (two PNGs from
//! `lamplight render`, say), skipping the tonemap. For scale: every channel off by one code
//! value gives ꟻLIP mean ≈ 0.03, PSNR ≈ 48 dB; a radiance error of 1/255 gives relMSE ≈ 1.4e-5
//! (`tests/metrics.rs` pins these).
//!
//! Every metric returns a per-pixel [`ErrorMap`] whose mean is the metric's own figure
//! (ꟻLIP mean, display MSE normalised to 0..1, relMSE) and which [`heatmap`] turns into an
//! image.
//!
//! Inputs are checked first: images of different sizes, a pixel buffer that does not match the
//! size, and NaN or infinite values are typed [`MetricError`]s, never panics.

use crate::hdr::HdrImage;

pub mod visibility;
use std::path::Path;

/// ε of [`relmse`]: keeps near-black reference pixels from dominating (radiance units).
pub const RELMSE_EPSILON: f64 = 1e-2;

/// Pixels per degree of visual angle at which ꟻLIP judges visibility (its default).
pub const FLIP_PIXELS_PER_DEGREE: f32 = nv_flip::DEFAULT_PIXELS_PER_DEGREE;

/// Which of the two compared images a problem is in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Which {
    Test,
    Reference,
}

impl std::fmt::Display for Which {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Which::Test => "test",
            Which::Reference => "reference",
        })
    }
}

/// Why two images could not be compared.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum MetricError {
    #[error(
        "image sizes differ: test is {}x{}, reference is {}x{}",
        test.0, test.1, reference.0, reference.1
    )]
    SizeMismatch {
        test: (u32, u32),
        reference: (u32, u32),
    },
    #[error("the {image} image is empty ({width}x{height})")]
    Empty {
        image: Which,
        width: u32,
        height: u32,
    },
    #[error("the {image} image holds {len} pixels but {width}x{height} needs {}", *width as u64 * *height as u64)]
    BadBuffer {
        image: Which,
        width: u32,
        height: u32,
        len: usize,
    },
    #[error("the {image} image has {pixels} pixel(s) with NaN or infinite values")]
    NonFinite { image: Which, pixels: usize },
    #[error("the {image} image is not one-channel: {pixels} pixel(s) differ between channels")]
    NotGrey { image: Which, pixels: usize },
}

/// Per-pixel error, row-major, top row first.
#[derive(Clone, Debug, PartialEq)]
pub struct ErrorMap {
    pub width: u32,
    pub height: u32,
    pub values: Vec<f32>,
    /// The value shown at the top of the colour map by [`heatmap`]: 1 for ꟻLIP (its own
    /// absolute scale), the map's maximum for PSNR and relMSE maps (so any error is visible).
    pub scale: f32,
}

impl ErrorMap {
    fn new(width: u32, height: u32, values: Vec<f32>, absolute_scale: Option<f32>) -> ErrorMap {
        let scale = absolute_scale.unwrap_or_else(|| values.iter().copied().fold(0.0, f32::max));
        ErrorMap {
            width,
            height,
            values,
            scale,
        }
    }

    pub fn mean(&self) -> f64 {
        mean(self.values.iter().map(|&v| v as f64))
    }
}

/// ꟻLIP of a test image against a reference.
#[derive(Clone, Debug, PartialEq)]
pub struct FlipResult {
    /// Mean per-pixel ꟻLIP error: the single figure ꟻLIP's authors recommend.
    pub mean: f64,
    pub p50: f64,
    pub p95: f64,
    pub max: f64,
    pub error_map: ErrorMap,
}

/// PSNR of the 8-bit display images.
#[derive(Clone, Debug, PartialEq)]
pub struct PsnrResult {
    /// `10·log10(255² / mse)`; `f64::INFINITY` for identical images.
    pub db: f64,
    /// Mean squared difference over pixels and RGB channels, in 8-bit code values (0..255).
    pub mse: f64,
    /// Per-pixel squared difference, averaged over channels, normalised to 0..1 (code/255).
    pub error_map: ErrorMap,
}

/// Relative MSE of linear HDR radiance.
#[derive(Clone, Debug, PartialEq)]
pub struct RelMseResult {
    /// `mean((t - r)² / (r² + ε))` over pixels and RGB channels, r the reference.
    pub value: f64,
    /// Per-pixel relative squared error, averaged over channels.
    pub error_map: ErrorMap,
}

/// All three metrics at one exposure, as the bench harness reports them.
#[derive(Clone, Debug, PartialEq)]
pub struct Metrics {
    pub flip: FlipResult,
    pub psnr: PsnrResult,
    pub relmse: RelMseResult,
}

/// Checks that two images can be compared.
pub fn check(test: &HdrImage, reference: &HdrImage) -> Result<(), MetricError> {
    for (image, img) in [(Which::Test, test), (Which::Reference, reference)] {
        let (width, height) = (img.width, img.height);
        if img.pixels.len() as u64 != width as u64 * height as u64 {
            return Err(MetricError::BadBuffer {
                image,
                width,
                height,
                len: img.pixels.len(),
            });
        }
        if img.pixels.is_empty() {
            return Err(MetricError::Empty {
                image,
                width,
                height,
            });
        }
    }
    if (test.width, test.height) != (reference.width, reference.height) {
        return Err(MetricError::SizeMismatch {
            test: (test.width, test.height),
            reference: (reference.width, reference.height),
        });
    }
    for (image, img) in [(Which::Test, test), (Which::Reference, reference)] {
        let pixels = img
            .pixels
            .iter()
            .filter(|p| p.iter().any(|c| !c.is_finite()))
            .count();
        if pixels > 0 {
            return Err(MetricError::NonFinite { image, pixels });
        }
    }
    Ok(())
}

fn rgb8(img: &image::RgbaImage) -> Vec<u8> {
    img.pixels()
        .flat_map(|p| [p.0[0], p.0[1], p.0[2]])
        .collect()
}

/// Checks that two display images can be compared: the same non-zero size.
pub fn check_display(
    test: &image::RgbaImage,
    reference: &image::RgbaImage,
) -> Result<(), MetricError> {
    for (image, img) in [(Which::Test, test), (Which::Reference, reference)] {
        if img.width() == 0 || img.height() == 0 {
            return Err(MetricError::Empty {
                image,
                width: img.width(),
                height: img.height(),
            });
        }
    }
    if test.dimensions() != reference.dimensions() {
        return Err(MetricError::SizeMismatch {
            test: test.dimensions(),
            reference: reference.dimensions(),
        });
    }
    Ok(())
}

/// LDR-ꟻLIP of `test` against `reference`, both tonemapped at `exposure` exactly as the GPU's
/// tonemap pass does ([`HdrImage::to_display`]).
pub fn flip(
    test: &HdrImage,
    reference: &HdrImage,
    exposure: f32,
) -> Result<FlipResult, MetricError> {
    check(test, reference)?;
    flip_display(&test.to_display(exposure), &reference.to_display(exposure))
}

/// `image` box-filtered down by `k` in each direction (its size a multiple of `k`),
/// averaging in linear light: `render --ssaa` turns a frame at `k` times the size
/// into supersampled ground truth.
pub fn box_downsample(image: &image::RgbaImage, k: u32) -> image::RgbaImage {
    use crate::shading::{linear_to_srgb, srgb_to_linear};
    let (w, h) = (image.width() / k, image.height() / k);
    let lut: Vec<f32> = (0..=255u8)
        .map(|v| srgb_to_linear(v as f32 / 255.0))
        .collect();
    image::RgbaImage::from_fn(w, h, |x, y| {
        let mut sum = [0.0f32; 4];
        for j in 0..k {
            for i in 0..k {
                let p = image.get_pixel(x * k + i, y * k + j).0;
                for c in 0..3 {
                    sum[c] += lut[p[c] as usize];
                }
                sum[3] += p[3] as f32 / 255.0;
            }
        }
        let n = (k * k) as f32;
        let encode = |v: f32| (v * 255.0).round().clamp(0.0, 255.0) as u8;
        image::Rgba([
            encode(linear_to_srgb(sum[0] / n)),
            encode(linear_to_srgb(sum[1] / n)),
            encode(linear_to_srgb(sum[2] / n)),
            encode(sum[3] / n),
        ])
    })
}

/// ꟻLIP of two 8-bit sRGB display images (alpha ignored), e.g. two PNGs.
pub fn flip_display(
    test: &image::RgbaImage,
    reference: &image::RgbaImage,
) -> Result<FlipResult, MetricError> {
    check_display(test, reference)?;
    let (width, height) = test.dimensions();
    let t = nv_flip::FlipImageRgb8::with_data(width, height, &rgb8(test));
    let r = nv_flip::FlipImageRgb8::with_data(width, height, &rgb8(reference));
    let values = nv_flip::flip(r, t, FLIP_PIXELS_PER_DEGREE).to_vec();
    let mut sorted = values.clone();
    sorted.sort_by(f32::total_cmp);
    let error_map = ErrorMap::new(width, height, values, Some(1.0));
    Ok(FlipResult {
        mean: error_map.mean(),
        p50: percentile(&sorted, 0.50),
        p95: percentile(&sorted, 0.95),
        max: *sorted.last().expect("checked non-empty") as f64,
        error_map,
    })
}

/// Nearest-rank percentile of sorted values, `q` in 0..=1.
fn percentile(sorted: &[f32], q: f64) -> f64 {
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1] as f64
}

fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    sum / n as f64
}

/// PSNR of the 8-bit display images of `test` and `reference` at `exposure`.
pub fn psnr(
    test: &HdrImage,
    reference: &HdrImage,
    exposure: f32,
) -> Result<PsnrResult, MetricError> {
    check(test, reference)?;
    psnr_display(&test.to_display(exposure), &reference.to_display(exposure))
}

/// PSNR of two 8-bit display images over their RGB channels (alpha ignored).
pub fn psnr_display(
    test: &image::RgbaImage,
    reference: &image::RgbaImage,
) -> Result<PsnrResult, MetricError> {
    check_display(test, reference)?;
    let (width, height) = test.dimensions();
    let values: Vec<f32> = test
        .pixels()
        .zip(reference.pixels())
        .map(|(t, r)| {
            let sq: f64 = (0..3)
                .map(|c| ((t.0[c] as f64 - r.0[c] as f64) / 255.0).powi(2))
                .sum();
            (sq / 3.0) as f32
        })
        .collect();
    let mse = mean(
        test.pixels()
            .zip(reference.pixels())
            .flat_map(|(t, r)| (0..3).map(move |c| (t.0[c] as f64 - r.0[c] as f64).powi(2))),
    );
    let db = if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0f64 * 255.0 / mse).log10()
    };
    Ok(PsnrResult {
        db,
        mse,
        error_map: ErrorMap::new(width, height, values, None),
    })
}

/// Relative MSE of linear radiance: `mean((t - r)² / (r² + ε))`, ε = [`RELMSE_EPSILON`].
pub fn relmse(test: &HdrImage, reference: &HdrImage) -> Result<RelMseResult, MetricError> {
    check(test, reference)?;
    let per_channel = |t: f32, r: f32| {
        let (t, r) = (t as f64, r as f64);
        (t - r).powi(2) / (r * r + RELMSE_EPSILON)
    };
    let per_pixel: Vec<f64> = test
        .pixels
        .iter()
        .zip(&reference.pixels)
        .map(|(t, r)| (0..3).map(|c| per_channel(t[c], r[c])).sum::<f64>() / 3.0)
        .collect();
    let value = mean(per_pixel.iter().copied());
    let values = per_pixel.into_iter().map(|v| v as f32).collect();
    Ok(RelMseResult {
        value,
        error_map: ErrorMap::new(test.width, test.height, values, None),
    })
}

/// Mean absolute error of one-channel images.
#[derive(Clone, Debug, PartialEq)]
pub struct MaeResult {
    /// `mean(abs(t - r))` over every pixel.
    pub mean: f64,
    /// The same over the pixels where the reference is above 0 (in an AO image, where
    /// a surface was seen: the sky is 0 in both and would dilute the mean).
    pub covered_mean: f64,
    pub covered_pixels: usize,
    pub max: f64,
    /// Per-pixel absolute error.
    pub error_map: ErrorMap,
}

/// Mean absolute error of two one-channel images, channel 0 of each pixel as stored
/// (the channels of a pixel must agree: a colour image is a [`MetricError::NotGrey`]).
pub fn mae(test: &HdrImage, reference: &HdrImage) -> Result<MaeResult, MetricError> {
    check(test, reference)?;
    for (image, img) in [(Which::Test, test), (Which::Reference, reference)] {
        let pixels = img
            .pixels
            .iter()
            .filter(|p| (p[0] - p[1]).abs() > 1e-6 || (p[0] - p[2]).abs() > 1e-6)
            .count();
        if pixels > 0 {
            return Err(MetricError::NotGrey { image, pixels });
        }
    }
    let values: Vec<f32> = test
        .pixels
        .iter()
        .zip(&reference.pixels)
        .map(|(t, r)| (t[0] - r[0]).abs())
        .collect();
    let covered: Vec<f64> = values
        .iter()
        .zip(&reference.pixels)
        .filter(|(_, r)| r[0] > 0.0)
        .map(|(v, _)| *v as f64)
        .collect();
    Ok(MaeResult {
        mean: mean(values.iter().map(|&v| v as f64)),
        covered_mean: if covered.is_empty() {
            0.0
        } else {
            mean(covered.iter().copied())
        },
        covered_pixels: covered.len(),
        max: values.iter().copied().fold(0.0, f32::max) as f64,
        error_map: ErrorMap::new(test.width, test.height, values, None),
    })
}

/// ꟻLIP, PSNR and relMSE at once (each image is tonemapped once).
pub fn all(test: &HdrImage, reference: &HdrImage, exposure: f32) -> Result<Metrics, MetricError> {
    check(test, reference)?;
    let (t, r) = (test.to_display(exposure), reference.to_display(exposure));
    Ok(Metrics {
        flip: flip_display(&t, &r)?,
        psnr: psnr_display(&t, &r)?,
        relmse: relmse(test, reference)?,
    })
}

/// The 256-entry magma colour map (black → purple → orange → pale yellow) ꟻLIP draws with.
pub fn magma() -> Vec<[u8; 3]> {
    nv_flip::magma_lut()
        .to_vec()
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect()
}

/// An error map drawn with [`magma`]: `value / scale` in 0..1 picks entry `round(255·v)`, the
/// same lookup ꟻLIP's own tool uses, so a ꟻLIP map looks as it does there. Black is no error.
pub fn heatmap(map: &ErrorMap) -> image::RgbaImage {
    let lut = magma();
    let inv = if map.scale > 0.0 {
        1.0 / map.scale
    } else {
        0.0
    };
    let mut out = image::RgbaImage::new(map.width, map.height);
    for (px, &v) in out.pixels_mut().zip(&map.values) {
        let i = ((v * inv).clamp(0.0, 1.0) * 255.0).round() as usize;
        let [r, g, b] = lut[i];
        *px = image::Rgba([r, g, b, 255]);
    }
    out
}

/// [`heatmap`] written as a PNG, atomically.
pub fn heatmap_png(map: &ErrorMap, path: &Path) -> std::io::Result<()> {
    crate::io::write_png(path, &heatmap(map))
}
