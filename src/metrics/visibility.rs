//! Shadow visibility compared per pixel: which receiver pixels a light reaches.
//!
//! A pixel's visibility is its radiance with shadows over its radiance without (one
//! light, no ambient or emission), so the same comparison serves the GPU (shadow maps
//! on and off) and the CPU reference (shadow rays on and off). A *receiver* pixel is
//! one the light reaches without shadows in both images. Mismatches:
//! - *acne*: lit in truth (visibility > 1/2), shadowed in the test;
//! - *leak* (peter-panning, light leaking): shadowed in truth, lit in the test.

use super::{MetricError, Which, check};
use crate::hdr::HdrImage;

/// Acne and leaks as counts of receiver pixels.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct VisibilityReport {
    pub receivers: usize,
    pub acne: usize,
    pub leaks: usize,
    /// Receivers the reference shadows (visibility ≤ 1/2).
    pub shadowed_in_truth: usize,
}

impl VisibilityReport {
    pub fn acne_fraction(&self) -> f64 {
        self.acne as f64 / self.receivers.max(1) as f64
    }

    pub fn leak_fraction(&self) -> f64 {
        self.leaks as f64 / self.receivers.max(1) as f64
    }

    /// Acne plus leaks, as a fraction of receiver pixels.
    pub fn mismatch_fraction(&self) -> f64 {
        (self.acne + self.leaks) as f64 / self.receivers.max(1) as f64
    }
}

fn luminance(p: [f32; 3]) -> f32 {
    0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2]
}

/// Per pixel: visibility in [0, 1], or `None` where the light does not reach it
/// unshadowed (below `threshold` times the image's brightest unshadowed pixel).
pub fn visibility(
    shadowed: &HdrImage,
    unshadowed: &HdrImage,
    threshold: f32,
    which: Which,
) -> Result<Vec<Option<f32>>, MetricError> {
    check(shadowed, unshadowed).map_err(|e| match e {
        MetricError::NonFinite { pixels, .. } => MetricError::NonFinite {
            image: which,
            pixels,
        },
        other => other,
    })?;
    let max = unshadowed
        .pixels
        .iter()
        .map(|p| luminance(*p))
        .fold(0.0f32, f32::max);
    let floor = (max * threshold).max(1e-12);
    Ok(shadowed
        .pixels
        .iter()
        .zip(&unshadowed.pixels)
        .map(|(s, u)| {
            let u = luminance(*u);
            (u > floor).then(|| (luminance(*s) / u).clamp(0.0, 1.0))
        })
        .collect())
}

/// Compares the test's visibility with the reference's (see the module docs).
/// Receivers: pixels at least `threshold` of the brightest unshadowed pixel in both.
pub fn compare_visibility(
    test_shadowed: &HdrImage,
    test_unshadowed: &HdrImage,
    ref_shadowed: &HdrImage,
    ref_unshadowed: &HdrImage,
    threshold: f32,
) -> Result<VisibilityReport, MetricError> {
    let t = visibility(test_shadowed, test_unshadowed, threshold, Which::Test)?;
    let r = visibility(ref_shadowed, ref_unshadowed, threshold, Which::Reference)?;
    if t.len() != r.len() {
        return Err(MetricError::SizeMismatch {
            test: (test_shadowed.width, test_shadowed.height),
            reference: (ref_shadowed.width, ref_shadowed.height),
        });
    }
    let mut rep = VisibilityReport::default();
    for (t, r) in t.iter().zip(&r) {
        let (Some(t), Some(r)) = (t, r) else {
            continue;
        };
        rep.receivers += 1;
        let (lit_t, lit_r) = (*t > 0.5, *r > 0.5);
        if !lit_r {
            rep.shadowed_in_truth += 1;
        }
        match (lit_r, lit_t) {
            (true, false) => rep.acne += 1,
            (false, true) => rep.leaks += 1,
            _ => {}
        }
    }
    Ok(rep)
}

/// A picture of the mismatches: grey receivers (light lit, dark shadowed in truth),
/// red acne, cyan leaks, black elsewhere.
pub fn mismatch_image(
    test: &[Option<f32>],
    reference: &[Option<f32>],
    width: u32,
    height: u32,
) -> image::RgbaImage {
    image::RgbaImage::from_fn(width, height, |x, y| {
        let i = (y * width + x) as usize;
        let px = match (
            test.get(i).copied().flatten(),
            reference.get(i).copied().flatten(),
        ) {
            (Some(t), Some(r)) => match (r > 0.5, t > 0.5) {
                (true, false) => [255, 0, 0],
                (false, true) => [0, 255, 255],
                (true, true) => [170, 170, 170],
                (false, false) => [60, 60, 60],
            },
            _ => [0, 0, 0],
        };
        image::Rgba([px[0], px[1], px[2], 255])
    })
}
