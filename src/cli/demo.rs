//! `lamplight demo`: the arena demo's options on the command line.

use super::{CliError, parse_method, parse_size};
use lamplight::demo::{DemoError, DemoOptions};
use lamplight::frame::LightingMethod;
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
    })
}
