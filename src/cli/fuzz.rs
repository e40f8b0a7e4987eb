//! `lamplight fuzz`: the loader's mutation fuzzer, as a timed run.

use super::CliError;
use lamplight::fuzz::{FuzzConfig, calibrate, run, seeds_in};
use std::path::PathBuf;
use std::time::Duration;

#[derive(clap::Args, Debug)]
pub struct FuzzArgs {
    /// Cases to run.
    #[arg(long, default_value_t = 100_000)]
    pub cases: u64,
    /// The run's seed; case I of seed S is the same input every time.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Folder searched (recursively) for seed `.gltf`/`.glb` files.
    #[arg(long, default_value = "assets")]
    pub corpus: PathBuf,
    /// Where inputs that panic, hang or allocate too much are written.
    #[arg(long, default_value = "out/fuzz-crashes")]
    pub crash_dir: PathBuf,
    /// Render every Nth loaded case at 64x64 on the GPU (0: never).
    #[arg(long, default_value_t = 0)]
    pub render_every: u64,
    /// A case running longer than this (milliseconds) is a hang.
    #[arg(long, default_value_t = 10_000)]
    pub timeout_ms: u64,
    /// A case allocating more than this many MiB at its peak is a finding.
    #[arg(long, default_value_t = 1024)]
    pub memory_limit_mib: usize,
    /// Write the report as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

pub fn run_fuzz(a: FuzzArgs) -> Result<(), CliError> {
    let mut seeds = seeds_in(&a.corpus).map_err(|e| {
        CliError::Invalid(format!(
            "cannot read the corpus {}: {e}",
            a.corpus.display()
        ))
    })?;
    if seeds.is_empty() {
        return Err(CliError::Invalid(format!(
            "no .gltf or .glb files under {}",
            a.corpus.display()
        )));
    }
    calibrate(&mut seeds);
    let n_seeds = seeds.len();
    let config = FuzzConfig {
        cases: a.cases,
        seed: a.seed,
        case_timeout: Duration::from_millis(a.timeout_ms),
        case_memory_limit: a.memory_limit_mib << 20,
        crash_dir: Some(a.crash_dir.clone()),
        render_every: a.render_every,
    };
    let r = run(seeds, &config);
    println!(
        "{} cases from {n_seeds} seed files in {:.1} s: {:.0} cases/s; {} loaded, {} typed errors of {} kinds; \
         {} panics, {} hangs, {} over the memory limit; slowest case {:.1} ms; largest peak allocation {}; \
         {} frames rendered ({} render errors); {} sanitiser warnings",
        r.cases,
        r.elapsed.as_secs_f64(),
        r.cases_per_second(),
        r.loaded,
        r.errors.values().sum::<u64>(),
        r.errors.len(),
        r.panics.len(),
        r.hangs.len(),
        r.memory.len(),
        r.slowest_case.as_secs_f64() * 1e3,
        r.max_case_bytes.map_or("not measured".into(), |b| format!(
            "{:.1} MiB",
            b as f64 / (1 << 20) as f64
        )),
        r.rendered,
        r.render_errors.len(),
        r.sanitizer_warnings,
    );
    println!("errors by kind: {:?}", r.errors);
    println!("mutations applied: {:?}", r.mutations);
    for f in r.panics.iter().chain(&r.hangs).chain(&r.memory) {
        println!(
            "FINDING case {} ({} + {:?}): {} -> {}",
            f.case,
            f.seed_file,
            f.mutations,
            f.what,
            f.reproducer
                .as_ref()
                .map_or("(not saved)".into(), |p| p.display().to_string())
        );
    }
    for e in &r.render_errors {
        println!("render error: {e}");
    }
    if let Some(path) = &a.json {
        let v = serde_json::json!({
            "cases": r.cases,
            "seed": a.seed,
            "seed_files": n_seeds,
            "seconds": r.elapsed.as_secs_f64(),
            "cases_per_second": r.cases_per_second(),
            "loaded": r.loaded,
            "errors": r.errors,
            "mutations": r.mutations,
            "panics": r.panics.len(),
            "hangs": r.hangs.len(),
            "memory_findings": r.memory.len(),
            "slowest_case_ms": r.slowest_case.as_secs_f64() * 1e3,
            "max_case_bytes": r.max_case_bytes,
            "rendered": r.rendered,
            "render_errors": r.render_errors,
        });
        lamplight::io::write_atomic(
            path,
            serde_json::to_string_pretty(&v)
                .unwrap_or_default()
                .as_bytes(),
        )
        .map_err(|source| CliError::Write {
            path: path.clone(),
            source,
        })?;
    }
    if r.findings() > 0 || !r.render_errors.is_empty() {
        return Err(CliError::Invalid(format!(
            "{} findings and {} render errors",
            r.findings(),
            r.render_errors.len()
        )));
    }
    Ok(())
}
