//! `lamplight bake` and `lamplight bake-merge`: lightmaps for a glTF scene's static
//! objects, in one process or in shares joined afterwards.

use super::CliError;
use lamplight::bake::{
    BakeReport, BakeSettings, DEFAULT_TEXEL_BUDGET, MergeOptions, ProbeBakeSettings, Selection,
    Tile, bake_status, bake_to_dir_with, merge_dir_with, texels_per_unit_for_budget, tile_from_env,
};
use std::path::PathBuf;

/// `--tile`: a share given by hand, or taken from the scheduler's environment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TileArg {
    Fixed(Tile),
    Auto,
}

fn parse_tile(s: &str) -> Result<TileArg, String> {
    if s == "auto" {
        Ok(TileArg::Auto)
    } else {
        Tile::parse(s).map(TileArg::Fixed)
    }
}

#[derive(clap::Args, Debug)]
pub struct BakeArgs {
    /// A .gltf or .glb file.
    pub scene: PathBuf,
    /// Output directory: manifest.json plus linear irradiance atlases (.exr) and the
    /// scene's reflection probes' baked cubes (.ktx2).
    #[arg(long)]
    pub out: PathBuf,
    /// Lightmap texels per world unit. Default: from --texel-budget and the static
    /// surface area.
    #[arg(long, conflicts_with = "texel_budget")]
    pub texels_per_unit: Option<f32>,
    /// Without --texels-per-unit, the density is chosen so that the static surfaces get
    /// about this many texels (default 1048576: one 1024 x 1024 atlas).
    #[arg(long)]
    pub texel_budget: Option<u64>,
    /// Samples per texel.
    #[arg(long, default_value_t = 64)]
    pub samples: u32,
    /// Diffuse bounces after the direct light.
    #[arg(long, default_value_t = 2)]
    pub bounces: u32,
    /// Random seed; the same seed gives the same lightmaps whatever the thread count.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Padding texels around each chart.
    #[arg(long, default_value_t = 2)]
    pub padding: u32,
    /// Largest atlas side in texels.
    #[arg(long, default_value_t = 4096)]
    pub max_atlas_size: u32,
    /// Run the edge-aware denoiser after tracing.
    #[arg(long)]
    pub denoise: bool,
    /// Which instances are static: `extras` (nodes with {"lamplight_static": true}),
    /// `all`, or `auto` (extras when any node or light carries lamplight's extras, else
    /// all, and it says so).
    #[arg(long = "static", default_value = "auto", value_parser = Selection::parse)]
    pub statics: Selection,
    /// Which lights are baked: `extras` ({"lamplight_baked": true} on the light or its
    /// node), `all` or `auto` (as --static). Other lights stay dynamic.
    #[arg(long, default_value = "auto", value_parser = Selection::parse)]
    pub bake_lights: Selection,
    /// Bake only share I of N (0-based) into OUT/shares/, for `lamplight bake-merge`;
    /// `auto` takes it from a Slurm job array (SLURM_ARRAY_TASK_ID) or a Kubernetes
    /// Indexed Job (JOB_COMPLETION_INDEX).
    #[arg(long, value_parser = parse_tile)]
    pub tile: Option<TileArg>,
    /// With --tile auto: the number of shares (else LAMPLIGHT_BAKE_SHARES, else the
    /// size of the Slurm array). Needed on Kubernetes and when re-running one task.
    #[arg(long, requires = "tile")]
    pub shares: Option<u32>,
    /// Also write each atlas, tonemapped (irradiance / pi, i.e. a white surface), as
    /// PREVIEW-<atlas>.png.
    #[arg(long)]
    pub preview: Option<PathBuf>,
    /// Rays per texel of each reflection probe's baked cube (glTF `lamplight_probe`
    /// nodes; 6 x 128² texels each, traced on the CPU); 0: bake no probes (the run time
    /// captures them).
    #[arg(long, default_value_t = 64)]
    pub probe_samples: u32,
    /// What the probes' rays trace, as `reference --effects` (reflections always on).
    /// Default: shadows,reflections,gi=2.
    #[arg(long, value_parser = lamplight::reference::Effects::parse)]
    pub probe_effects: Option<lamplight::reference::Effects>,
    /// The environment map (.hdr, .exr, .ktx2) the baked probes see; without it, the
    /// view's default uniform ambient. The run time's `--environment` should match.
    #[arg(long)]
    pub environment: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(clap::Args, Debug)]
pub struct BakeMergeArgs {
    /// The scene the shares were baked from.
    pub scene: PathBuf,
    /// The directory the shares were baked into (`--out` of `lamplight bake --tile`).
    #[arg(long)]
    pub out: PathBuf,
    /// Delete shares of other bakes (other inputs or settings) instead of refusing.
    #[arg(long)]
    pub discard_stale: bool,
}

#[derive(clap::Args, Debug)]
pub struct BakeStatusArgs {
    /// The bake directory (`--out` of `lamplight bake --tile`).
    pub dir: PathBuf,
    /// The scene: shares not baked from it as it is now are stale. Without it, the set
    /// holding the newest file is the current one.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Exit with an error unless every share is done (or the bake merged).
    #[arg(long)]
    pub check: bool,
}

fn load(path: &std::path::Path) -> Result<lamplight::scene::Scene, CliError> {
    let scene = lamplight::scene::load_gltf(path).map_err(|source| CliError::Scene {
        path: path.to_path_buf(),
        source,
    })?;
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    Ok(scene)
}

fn report(r: BakeReport, warnings: Vec<String>) {
    for w in warnings {
        eprintln!("warning: {w}");
    }
    match r {
        BakeReport::UpToDate { manifest } => {
            println!("up to date: {}", manifest.display())
        }
        BakeReport::Written {
            manifest,
            atlases,
            texels,
            seconds,
            seam_error,
        } => println!(
            "baked {texels} texels into {} atlas(es) in {seconds:.2} s ({} threads); seam error {:.4} -> {:.4}; manifest {}",
            atlases.len(),
            rayon::current_num_threads(),
            seam_error.0,
            seam_error.1,
            manifest.display()
        ),
        BakeReport::Share {
            path,
            tile,
            texels,
            seconds,
        } => println!(
            "baked share {}/{} of {texels} texels in {seconds:.2} s ({} threads) -> {}",
            tile.index,
            tile.count,
            rayon::current_num_threads(),
            path.display()
        ),
    }
}

pub fn run(a: BakeArgs) -> Result<(), CliError> {
    let tile = match a.tile {
        None => {
            if a.shares.is_some() {
                return Err(CliError::Invalid("--shares goes with --tile auto".into()));
            }
            None
        }
        Some(TileArg::Fixed(t)) => {
            if a.shares.is_some_and(|n| n != t.count) {
                return Err(CliError::Invalid(format!(
                    "--shares {} contradicts --tile {}/{}",
                    a.shares.unwrap_or(0),
                    t.index,
                    t.count
                )));
            }
            Some(t)
        }
        Some(TileArg::Auto) => {
            let s = tile_from_env(a.shares).map_err(lamplight::bake::BakeError::from)?;
            eprintln!(
                "share {}/{} from the environment ({})",
                s.tile.index, s.tile.count, s.source
            );
            Some(s.tile)
        }
    };
    let scene = load(&a.scene)?;
    let mut settings = BakeSettings {
        texels_per_unit: a.texels_per_unit.unwrap_or(1.0),
        samples: a.samples,
        bounces: a.bounces,
        seed: a.seed,
        padding: a.padding,
        max_atlas_size: a.max_atlas_size,
        denoise: a.denoise,
        statics: a.statics,
        lights: a.bake_lights,
    };
    let (resolved, notes) = settings.resolve(&scene);
    for n in notes {
        eprintln!("note: {n}");
    }
    settings = resolved;
    if a.texels_per_unit.is_none() {
        let budget = a.texel_budget.unwrap_or(DEFAULT_TEXEL_BUDGET);
        settings.texels_per_unit = texels_per_unit_for_budget(&scene, &settings, budget)?;
        eprintln!(
            "note: {} texels per unit, for a budget of {budget} texels over the static surfaces (--texels-per-unit or --texel-budget to change)",
            settings.texels_per_unit
        );
    }
    let mut probes = ProbeBakeSettings {
        samples: a.probe_samples,
        ..ProbeBakeSettings::default()
    };
    if let Some(e) = a.probe_effects {
        probes.effects = e;
    }
    if let Some(path) = &a.environment {
        let env = lamplight::environment::Environment::load(path, 1.0)?;
        for w in env.warnings() {
            eprintln!("warning: {w}");
        }
        probes.environment = Some(env.shared());
    }
    let (r, w) = bake_to_dir_with(&scene, &settings, &probes, &a.out, tile, !a.quiet)?;
    let written = matches!(r, BakeReport::Written { .. });
    report(r, w);
    if written {
        let maps = lamplight::bake::Lightmaps::load(&a.out)
            .map_err(|e| CliError::Invalid(e.to_string()))?;
        for p in &maps.manifest.probes {
            println!(
                "baked probe `{}`: 6 x {}² texels, {} rays each, in {:.2} s -> {}",
                p.name,
                p.face_size,
                a.probe_samples,
                p.seconds,
                a.out.join(&p.file).display()
            );
        }
    }
    if let Some(p) = &a.preview {
        let maps = lamplight::bake::Lightmaps::load(&a.out)
            .map_err(|e| CliError::Invalid(e.to_string()))?;
        for (i, img) in maps.atlases.iter().enumerate() {
            let path = PathBuf::from(format!("{}-{i}.png", p.display()));
            lamplight::io::write_png(&path, &img.to_display(1.0 / std::f32::consts::PI))
                .map_err(|source| CliError::Write { path, source })?;
        }
    }
    Ok(())
}

pub fn run_merge(a: BakeMergeArgs) -> Result<(), CliError> {
    let scene = load(&a.scene)?;
    let start = std::time::Instant::now();
    let (r, w) = merge_dir_with(
        &scene,
        &a.out,
        MergeOptions {
            discard_stale: a.discard_stale,
        },
    )?;
    match r {
        BakeReport::Written {
            manifest,
            atlases,
            texels,
            seconds,
            ..
        } => {
            for w in w {
                eprintln!("warning: {w}");
            }
            println!(
                "merged {texels} texels into {} atlas(es) in {:.2} s (the shares traced for {seconds:.2} s); manifest {}",
                atlases.len(),
                start.elapsed().as_secs_f64(),
                manifest.display()
            );
        }
        r => report(r, w),
    }
    Ok(())
}

pub fn run_status(a: BakeStatusArgs) -> Result<(), CliError> {
    let scene = a.scene.as_deref().map(load).transpose()?;
    let status = bake_status(&a.dir, scene.as_ref())?;
    print!("{status}");
    if a.check && !status.complete() {
        let left = status.current.as_ref().map_or(0, |c| c.missing().len());
        return Err(CliError::Invalid(format!(
            "the bake in {} is not complete ({left} share(s) not done)",
            a.dir.display()
        )));
    }
    Ok(())
}
