//! `lamplight compare`: error metrics between two images, and an optional heatmap.
//!
//! An `.exr` is linear radiance: ꟻLIP and PSNR see it tonemapped at `--exposure`, exactly as the
//! GPU's tonemap pass would show it, and relMSE sees the radiance. Any other file (a PNG from
//! `lamplight render`) is already a display image: ꟻLIP and PSNR use its pixels as they are and
//! relMSE its sRGB-decoded values. relMSE between one of each compares unlike things and is
//! refused.

use super::CliError;
use lamplight::hdr::HdrImage;
use lamplight::metrics;
use std::path::{Path, PathBuf};

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum MetricKind {
    Flip,
    Psnr,
    Relmse,
    /// Mean absolute error of one-channel images (`render --view ao`, `reference --aov
    /// ao`): PNG values as stored (code/255, not sRGB-decoded), EXR channel values.
    Mae,
}

#[derive(clap::Args, Debug)]
pub struct CompareArgs {
    /// The image under test (.exr linear radiance, or .png display image).
    pub test: PathBuf,
    /// The reference image (.exr or .png).
    pub reference: PathBuf,
    /// One metric; FLIP, PSNR and relMSE without it.
    #[arg(long, value_enum)]
    pub metric: Option<MetricKind>,
    /// Write the per-pixel error as a magma heatmap PNG (ꟻLIP's map unless --metric says
    /// otherwise; PSNR and relMSE maps are scaled to their worst pixel).
    #[arg(long)]
    pub heatmap: Option<PathBuf>,
    /// Exposure at which .exr inputs are tonemapped for ꟻLIP and PSNR.
    #[arg(long, default_value_t = 1.0)]
    pub exposure: f32,
}

/// An input image in the domains the metrics need.
struct Input {
    /// Linear values: radiance from an EXR, sRGB-decoded values from a PNG.
    linear: HdrImage,
    /// The 8-bit file itself, for display-domain metrics; `None` for an EXR.
    display: Option<image::RgbaImage>,
}

impl Input {
    fn load(path: &Path) -> Result<Input, CliError> {
        let linear = HdrImage::load(path).map_err(|e| CliError::Invalid(e.to_string()))?;
        let is_exr = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("exr"));
        let display = if is_exr {
            None
        } else {
            let img = image::open(path)
                .map_err(|e| CliError::Invalid(format!("cannot read {}: {e}", path.display())))?;
            Some(img.to_rgba8())
        };
        Ok(Input { linear, display })
    }

    /// The values as stored: an EXR's, or a PNG's codes / 255.
    fn stored(&self) -> HdrImage {
        match &self.display {
            None => self.linear.clone(),
            Some(png) => HdrImage {
                width: png.width(),
                height: png.height(),
                pixels: png
                    .pixels()
                    .map(|p| [0, 1, 2].map(|c| p[c] as f32 / 255.0))
                    .collect(),
            },
        }
    }

    fn display(&self, exposure: f32) -> image::RgbaImage {
        self.display
            .clone()
            .unwrap_or_else(|| self.linear.to_display(exposure))
    }
}

fn metric_error(e: metrics::MetricError) -> CliError {
    CliError::Invalid(format!("cannot compare: {e}"))
}

pub fn run(a: CompareArgs) -> Result<(), CliError> {
    if !(a.exposure.is_finite() && a.exposure > 0.0) {
        return Err(CliError::Invalid(format!(
            "--exposure must be a positive number, not {}",
            a.exposure
        )));
    }
    let test = Input::load(&a.test)?;
    let reference = Input::load(&a.reference)?;
    metrics::check(&test.linear, &reference.linear).map_err(metric_error)?;
    let (td, rd) = (test.display(a.exposure), reference.display(a.exposure));
    let both_exr = test.display.is_none() && reference.display.is_none();
    let mixed = test.display.is_none() != reference.display.is_none();

    if a.metric == Some(MetricKind::Mae) {
        let m = metrics::mae(&test.stored(), &reference.stored()).map_err(metric_error)?;
        println!(
            "{} vs reference {} ({}x{}, one channel)",
            a.test.display(),
            a.reference.display(),
            test.linear.width,
            test.linear.height,
        );
        println!(
            "  MAE     {:.5}  (covered pixels {:.5} over {}; max {:.4})",
            m.mean, m.covered_mean, m.covered_pixels, m.max
        );
        if let Some(path) = &a.heatmap {
            metrics::heatmap_png(&m.error_map, path).map_err(|source| CliError::Write {
                path: path.clone(),
                source,
            })?;
        }
        return Ok(());
    }
    let wants = |m: MetricKind| a.metric.is_none_or(|w| w == m);
    let exposure_note = if test.display.is_none() || reference.display.is_none() {
        format!(", EXR tonemapped at exposure {}", a.exposure)
    } else {
        String::new()
    };
    println!(
        "{} vs reference {} ({}x{}{exposure_note})",
        a.test.display(),
        a.reference.display(),
        test.linear.width,
        test.linear.height,
    );
    let mut heatmap: Option<(&str, metrics::ErrorMap)> = None;
    if wants(MetricKind::Flip) {
        let f = metrics::flip_display(&td, &rd).map_err(metric_error)?;
        println!(
            "  FLIP    mean {:.5}  p50 {:.5}  p95 {:.5}  max {:.5}",
            f.mean, f.p50, f.p95, f.max
        );
        heatmap.get_or_insert(("FLIP, absolute 0..1", f.error_map));
    }
    if wants(MetricKind::Psnr) {
        let p = metrics::psnr_display(&td, &rd).map_err(metric_error)?;
        println!("  PSNR    {:.2} dB  (display MSE {:.4})", p.db, p.mse);
        let (worst, over) = channel_error(&td, &rd);
        println!(
            "  max channel error {worst}/255  ({:.4}% of pixels off by more than 2/255)",
            over * 100.0
        );
        heatmap.get_or_insert(("PSNR squared error, scaled to its maximum", p.error_map));
    }
    if wants(MetricKind::Relmse) {
        if mixed {
            let why = "one input is a linear EXR, the other an 8-bit display image";
            if a.metric == Some(MetricKind::Relmse) {
                return Err(CliError::Invalid(format!("relMSE refused: {why}")));
            }
            println!("  relMSE  n/a ({why})");
        } else {
            let m = metrics::relmse(&test.linear, &reference.linear).map_err(metric_error)?;
            let domain = if both_exr {
                "linear radiance"
            } else {
                "sRGB-decoded display values"
            };
            println!(
                "  relMSE  {:.4e}  ({domain}, eps {})",
                m.value,
                metrics::RELMSE_EPSILON
            );
            heatmap.get_or_insert(("relMSE, scaled to its maximum", m.error_map));
        }
    }
    if let (Some(path), Some((what, map))) = (&a.heatmap, heatmap) {
        metrics::heatmap_png(&map, path).map_err(|source| CliError::Write {
            path: path.clone(),
            source,
        })?;
        println!(
            "  heatmap ({what}; top of scale {:.4}) -> {}",
            map.scale,
            path.display()
        );
    }
    Ok(())
}

/// The largest 8-bit channel difference between two display images, and the fraction of
/// pixels with a channel off by more than 2 levels.
fn channel_error(a: &image::RgbaImage, b: &image::RgbaImage) -> (u8, f64) {
    let mut worst = 0u8;
    let mut over = 0usize;
    for (p, q) in a.pixels().zip(b.pixels()) {
        let d = (0..3).map(|k| p[k].abs_diff(q[k])).max().unwrap_or(0);
        worst = worst.max(d);
        over += (d > 2) as usize;
    }
    (worst, over as f64 / a.pixels().len().max(1) as f64)
}
