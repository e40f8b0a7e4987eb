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

pub fn run(a: BenchArgs) -> Result<(), CliError> {
    let spec = BenchSpec::load(&a.spec).map_err(bench_error)?;
    let out = a
        .out
        .unwrap_or_else(|| PathBuf::from("out/bench").join(&spec.name));
    // Until the CPU reference renderer is connected here (it will read `spec.reference`), a
    // scene's ground truth must come from its `reference_image`.
    let reference = |_frame: &FrameData| -> Result<HdrImage, String> {
        Err(
            "no reference renderer is connected to `lamplight bench` yet; give the scene a \
             `reference_image` (an .exr of its ground truth at the bench size)"
                .into(),
        )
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
