//! `lamplight bake` and `lamplight bake-merge`: lightmaps for a glTF scene's static
//! objects, in one process or in shares joined afterwards.

use super::CliError;
use lamplight::bake::{BakeReport, BakeSettings, Selection, Tile, bake_to_dir, merge_dir};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct BakeArgs {
    /// A .gltf or .glb file.
    pub scene: PathBuf,
    /// Output directory: manifest.json plus linear irradiance atlases (.exr).
    #[arg(long)]
    pub out: PathBuf,
    /// Lightmap texels per world unit.
    #[arg(long, default_value_t = 8.0)]
    pub texels_per_unit: f32,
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
    /// Which instances are static: `extras` (nodes with {"lamplight_static": true}) or `all`.
    #[arg(long = "static", default_value = "extras", value_parser = Selection::parse)]
    pub statics: Selection,
    /// Which lights are baked: `extras` ({"lamplight_baked": true} on the light or its
    /// node) or `all`. Other lights stay dynamic.
    #[arg(long, default_value = "extras", value_parser = Selection::parse)]
    pub bake_lights: Selection,
    /// Bake only share I of N (0-based) into OUT/shares/, for `lamplight bake-merge`.
    #[arg(long, value_parser = Tile::parse)]
    pub tile: Option<Tile>,
    /// Also write each atlas, tonemapped (irradiance / pi, i.e. a white surface), as
    /// PREVIEW-<atlas>.png.
    #[arg(long)]
    pub preview: Option<PathBuf>,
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
        BakeReport::Share { path, texels } => {
            println!("baked share of {texels} texels -> {}", path.display())
        }
    }
}

pub fn run(a: BakeArgs) -> Result<(), CliError> {
    let scene = load(&a.scene)?;
    let settings = BakeSettings {
        texels_per_unit: a.texels_per_unit,
        samples: a.samples,
        bounces: a.bounces,
        seed: a.seed,
        padding: a.padding,
        max_atlas_size: a.max_atlas_size,
        denoise: a.denoise,
        statics: a.statics,
        lights: a.bake_lights,
    };
    let (r, w) = bake_to_dir(&scene, &settings, &a.out, a.tile, !a.quiet)
        .map_err(|e| CliError::Invalid(e.to_string()))?;
    report(r, w);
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
    let (r, w) = merge_dir(&scene, &a.out).map_err(|e| CliError::Invalid(e.to_string()))?;
    report(r, w);
    Ok(())
}
