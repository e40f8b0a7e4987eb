//! `lamplight bench`: time renderer configurations and measure their error against a reference.
//! The spec format is documented in `lamplight::bench::spec` and `assets/bench/core.toml`.

use super::CliError;
use lamplight::bench::{self, BenchSpec};
use lamplight::frame::FrameData;
use lamplight::hdr::HdrImage;
use lamplight::render::GpuContext;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// The bench spec (TOML).
    pub spec: PathBuf,
    /// Output folder for results.csv, results.md, plot.png, images, heatmaps and the
    /// reference cache [default: out/bench/SPEC_NAME].
    #[arg(long)]
    pub out: Option<PathBuf>,
}

fn bench_error(e: bench::BenchError) -> CliError {
    let mut msg = e.to_string();
    let mut source = std::error::Error::source(&e);
    while let Some(s) = source {
        msg += &format!(": {s}");
        source = s.source();
    }
    CliError::Invalid(msg)
}

/// The spec's `[reference]` table: `spp` (default 1), `seed` (0), `effects` (a string
/// as for `lamplight reference --effects`, default none: the GPU core's lighting),
/// `jitter` (false).
fn reference_settings(
    t: &toml::Table,
) -> Result<lamplight::reference::ReferenceSettings, CliError> {
    let mut s = lamplight::reference::ReferenceSettings::default();
    for (key, value) in t {
        let bad = || CliError::Invalid(format!("[reference] {key} = {value}: wrong type"));
        match key.as_str() {
            "spp" => s.spp = value.as_integer().filter(|v| *v > 0).ok_or_else(bad)? as u32,
            "seed" => s.seed = value.as_integer().filter(|v| *v >= 0).ok_or_else(bad)? as u64,
            "jitter" => s.pixel_jitter = value.as_bool().ok_or_else(bad)?,
            "effects" => {
                s.effects = lamplight::reference::Effects::parse(value.as_str().ok_or_else(bad)?)
                    .map_err(|e| CliError::Invalid(format!("[reference] effects: {e}")))?
            }
            other => {
                return Err(CliError::Invalid(format!(
                    "[reference] has unknown key `{other}`; known: spp, seed, effects, jitter"
                )));
            }
        }
    }
    Ok(s)
}

pub fn run(a: BenchArgs) -> Result<(), CliError> {
    let spec = BenchSpec::load(&a.spec).map_err(bench_error)?;
    let out = a
        .out
        .unwrap_or_else(|| PathBuf::from("out/bench").join(&spec.name));
    let settings = reference_settings(&spec.reference)?;
    let reference = |frame: &FrameData| -> Result<HdrImage, String> {
        lamplight::reference::render_reference(frame, &settings, true).map_err(|e| e.to_string())
    };
    let ctx = GpuContext::headless()?;
    eprintln!(
        "bench `{}`: {} scene(s) x {} config(s) at {}x{} on {}",
        spec.name,
        spec.scenes.len(),
        spec.configs.len(),
        spec.width,
        spec.height,
        ctx.adapter_name()
    );
    let report = bench::run(&ctx, &spec, &out, &reference, &mut |line| {
        eprintln!("{line}")
    })
    .map_err(bench_error)?;
    println!(
        "{} rows -> {}, {}, {}",
        report.rows.len(),
        report.csv.display(),
        report.markdown.display(),
        report.plot.display()
    );
    Ok(())
}
