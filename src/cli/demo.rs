//! `lamplight demo`: the arena demo's options on the command line.

use super::{CliError, parse_exposure, parse_method, parse_size, parse_tonemap};
use lamplight::demo::{DemoError, DemoOptions};
use lamplight::frame::{Exposure, LightingMethod, Tonemap};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct DemoArgs {
    /// Number of moving point lights in the generated arena [default: 64]; a `--scene`
    /// brings its own.
    #[arg(long, conflicts_with = "scene")]
    pub lights: Option<usize>,
    /// Render headless to `--out` even when a display is available.
    #[arg(long)]
    pub headless: bool,
    /// Where the headless frame goes.
    #[arg(long, default_value = "out/demo.png")]
    pub out: PathBuf,
    /// Window or headless image size.
    #[arg(long, default_value = "1280x720", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Quit after this many frames (0: run until closed). Headless renders this many (at least 1).
    #[arg(long, default_value_t = 0)]
    pub frames: u64,
    /// The lighting method to start with (M cycles it).
    #[arg(long, default_value = "auto", value_parser = parse_method)]
    pub method: LightingMethod,
    /// Show this .gltf / .glb scene (its point lights move) instead of the arena.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// A bake directory of `--scene` (`lamplight bake`): its static instances take their
    /// light from the lightmaps, and its baked lights stay where the bake saw them.
    #[arg(long, requires = "scene")]
    pub lightmaps: Option<PathBuf>,
    /// An EV100 or `auto` (adapts over time) [default: the camera's, else auto].
    #[arg(long, value_parser = parse_exposure, allow_hyphen_values = true)]
    pub exposure: Option<Exposure>,
    /// aces | agx | pbr-neutral | clamp (T cycles them).
    #[arg(long, default_value = "aces", value_parser = parse_tonemap)]
    pub tonemap: Tonemap,
    /// Leave a `--scene` without lights unlit instead of using the default rig.
    #[arg(long)]
    pub no_default_lights: bool,
    /// Headless soak for this many seconds: lights and objects spawned and despawned
    /// every frame, resizes, methods and views cycled; fails on an error or memory growth.
    #[arg(long, value_name = "SECONDS")]
    pub soak: Option<f64>,
    /// The soak's per-second curve (CSV; a JSON summary is written beside it).
    #[arg(long, default_value = "out/soak.csv")]
    pub soak_out: PathBuf,
    /// An environment map, a 2:1 equirect (.hdr, .exr) or a .ktx2 cube: sky and image-based light.
    #[arg(long)]
    pub environment: Option<PathBuf>,
    /// Multiplies the environment's radiance.
    #[arg(long, default_value_t = 1.0, requires = "environment")]
    pub environment_intensity: f32,
}

pub fn run(a: Option<DemoArgs>) -> Result<(), CliError> {
    let options = match a {
        Some(a) => DemoOptions {
            lights: a.lights.unwrap_or(DemoOptions::default().lights),
            headless: a.headless,
            out: a.out,
            size: a.size,
            frames: a.frames,
            method: a.method,
            scene: a.scene,
            lightmaps: a.lightmaps,
            exposure: a.exposure,
            tonemap: a.tonemap,
            no_default_lights: a.no_default_lights,
            soak: a.soak,
            soak_out: a.soak_out,
            environment: a.environment,
            environment_intensity: a.environment_intensity,
        },
        None => DemoOptions::default(),
    };
    lamplight::demo::run(options).map_err(|e| match e {
        DemoError::Gpu(e) => CliError::Gpu(e),
        DemoError::Write { path, source } => CliError::Write { path, source },
        DemoError::Window(w) => CliError::Window(w),
        DemoError::Scene { path, source } => CliError::Scene { path, source },
        DemoError::Lightmaps(e) => CliError::Lightmaps(e),
        DemoError::Render(e) => CliError::Render(e),
        DemoError::Soak(why) => CliError::Invalid(format!("soak failed: {why}")),
        DemoError::Environment(e) => CliError::Environment(e),
    })
}
