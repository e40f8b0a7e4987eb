//! Command-line interface.

mod bake;
mod bake_bench;
mod bench;
mod compare;
mod demo;
mod env_to_ktx2;
mod fuzz;
mod reference;
mod render;

use clap::{Parser, Subcommand};
use lamplight::frame::{DebugView, Exposure, LightingMethod, Tonemap};
use std::path::PathBuf;

#[derive(Parser, Debug)]
#[command(
    name = "lamplight",
    version,
    about = "Deferred renderer for bevy_ecs games. Without a command, runs the demo."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Render a glTF scene headless to a PNG.
    Render(render::RenderArgs),
    /// Ray trace a glTF scene on the CPU to a ground-truth HDR image (EXR).
    Reference(reference::ReferenceArgs),
    /// The arena demo with many moving lights (a window, or headless without a display).
    Demo(demo::DemoArgs),
    /// Error metrics (FLIP, PSNR, relMSE) between two images, with an optional heatmap.
    Compare(compare::CompareArgs),
    /// Bake lightmaps for the static objects of a glTF scene (HDR atlases + manifest).
    Bake(bake::BakeArgs),
    /// Join the shares of `bake --tile I/N` into the finished lightmaps.
    BakeMerge(bake::BakeMergeArgs),
    /// The shares of a bake directory: done, running, missing, stale, and an ETA.
    BakeStatus(bake::BakeStatusArgs),
    /// Measure the baker: relMSE over bake time (vs a converged bake and the path tracer),
    /// throughput, scaling with texels and triangles.
    BakeBench(bake_bench::BakeBenchArgs),
    /// Time renderer configurations and measure their error against a reference (TOML spec).
    Bench(bench::BenchArgs),
    /// Convert an environment map to a KTX2 cube map (RGB9E5 or RGBA16F).
    EnvToKtx2(env_to_ktx2::EnvToKtx2Args),
    /// Mutation-fuzz the glTF loader from the scenes in a folder; non-zero exit on a
    /// panic, hang or runaway allocation.
    Fuzz(fuzz::FuzzArgs),
}

/// Why a command failed.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    #[error("cannot load scene {path}")]
    Scene {
        path: PathBuf,
        source: lamplight::scene::SceneError,
    },
    #[error(transparent)]
    Gpu(#[from] lamplight::render::GpuError),
    #[error("cannot write {path}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Lightmaps(#[from] lamplight::bake::LightmapError),
    #[error(transparent)]
    Render(#[from] lamplight::render::RenderError),
    #[error(transparent)]
    Bake(#[from] lamplight::bake::BakeError),
    #[error(transparent)]
    Environment(#[from] lamplight::environment::EnvironmentError),
    #[error("{0}")]
    Invalid(String),
    #[error("window: {0}")]
    Window(String),
    #[error(transparent)]
    AmbientOcclusion(#[from] lamplight::frame::AoError),
}

pub fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Some(Command::Render(a)) => render::run(a),
        Some(Command::Reference(a)) => reference::run(a),
        Some(Command::Demo(a)) => demo::run(Some(a)),
        Some(Command::Compare(a)) => compare::run(a),
        Some(Command::Bench(a)) => bench::run(a),
        Some(Command::Fuzz(a)) => fuzz::run_fuzz(a),
        Some(Command::EnvToKtx2(a)) => env_to_ktx2::run(a),
        Some(Command::Bake(a)) => bake::run(a),
        Some(Command::BakeMerge(a)) => bake::run_merge(a),
        Some(Command::BakeStatus(a)) => bake::run_status(a),
        Some(Command::BakeBench(a)) => bake_bench::run(a),
        None => demo::run(None),
    }
}

/// `WIDTHxHEIGHT`, each 1..=16384.
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("`{s}` is not WIDTHxHEIGHT, e.g. 1280x720"))?;
    let parse = |v: &str| {
        v.trim()
            .parse::<u32>()
            .map_err(|_| format!("`{v}` in `{s}` is not a whole number"))
    };
    let (w, h) = (parse(w)?, parse(h)?);
    if w == 0 || h == 0 || w > 16384 || h > 16384 {
        return Err(format!("size {w}x{h} is outside 1x1..16384x16384"));
    }
    Ok((w, h))
}

pub fn parse_method(s: &str) -> Result<LightingMethod, String> {
    LightingMethod::parse(s).ok_or_else(|| {
        format!(
            "unknown lighting method `{s}`; one of: {}",
            LightingMethod::ALL.map(|v| v.name()).join(", ")
        )
    })
}

/// `--ao`, `--ao-radius`, `--ao-quality`, `--ao-intensity` (`render`).
#[derive(clap::Args, Debug, Clone)]
pub struct AoArgs {
    /// Screen-space ambient occlusion of the ambient and baked light: auto | off | ssao
    /// (auto: ssao on a hardware GPU, off on a CPU adapter)
    #[arg(long = "ao", default_value = "auto", value_parser = parse_ao_mode)]
    pub mode: lamplight::frame::AoMode,
    /// Distance in metres within which geometry occludes
    #[arg(long, default_value_t = lamplight::frame::AmbientOcclusion::DEFAULT.radius, allow_negative_numbers = true)]
    pub ao_radius: f32,
    /// SSAO preset (slices × steps per side): low 1×2 | medium 2×3 | high 3×4 | ultra 6×6
    #[arg(long, default_value = "high", value_parser = parse_ao_quality)]
    pub ao_quality: lamplight::frame::AoQuality,
    /// Exponent on the AO visibility (1: as defined, larger darkens)
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub ao_intensity: f32,
}

impl AoArgs {
    /// The settings, or the typed error naming a bad radius or intensity.
    pub fn settings(
        &self,
    ) -> Result<lamplight::frame::AmbientOcclusion, lamplight::frame::AoError> {
        lamplight::frame::AmbientOcclusion {
            mode: self.mode,
            radius: self.ao_radius,
            quality: self.ao_quality,
            intensity: self.ao_intensity,
        }
        .validated()
    }
}

fn parse_ao_mode(s: &str) -> Result<lamplight::frame::AoMode, String> {
    lamplight::frame::AoMode::parse(s).map_err(|e| e.to_string())
}

pub fn parse_ao_quality(s: &str) -> Result<lamplight::frame::AoQuality, String> {
    lamplight::frame::AoQuality::parse(s).map_err(|e| e.to_string())
}

pub fn parse_view(s: &str) -> Result<DebugView, String> {
    DebugView::parse(s).ok_or_else(|| {
        format!(
            "unknown view `{s}`; one of: {}",
            DebugView::ALL.map(|v| v.name()).join(", ")
        )
    })
}

/// Median of a non-empty list.
/// How `render` and `reference` look at a scene: exposure, tonemap, camera, default lights.
#[derive(clap::Args, Debug, Clone)]
pub struct LookArgs {
    /// An EV100 (exposure value at ISO 100: multiplier 1 / (1.2 * 2^EV100)) or `auto`
    /// (metered from the frame: its average luminance maps to 0.18). [default: the
    /// camera's `lamplight_exposure` extras, else auto]
    #[arg(long, value_parser = parse_exposure, allow_hyphen_values = true)]
    pub exposure: Option<Exposure>,
    /// aces | agx | pbr-neutral | clamp (none)
    #[arg(long, default_value = "aces", value_parser = parse_tonemap)]
    pub tonemap: Tonemap,
    /// Draw from the camera of this name, or at this index in the file's order.
    #[arg(long)]
    pub camera: Option<String>,
    /// Leave a scene without lights unlit instead of lighting it with the default rig.
    #[arg(long)]
    pub no_default_lights: bool,
    /// An environment map: an equirectangular (2:1) .hdr or .exr, or a .ktx2 cube map
    /// (RGB9E5 or RGBA16F): the sky, and the image-based light (diffuse and specular) that replaces the uniform ambient.
    #[arg(long)]
    pub environment: Option<PathBuf>,
    /// Multiplies the environment's radiance.
    #[arg(long, default_value_t = 1.0, requires = "environment")]
    pub environment_intensity: f32,
}

impl LookArgs {
    /// The `--environment` map, loaded and checked; its warnings (clamped texels) go
    /// to stderr.
    pub fn load_environment(
        &self,
    ) -> Result<Option<std::sync::Arc<lamplight::environment::Environment>>, CliError> {
        let Some(path) = &self.environment else {
            return Ok(None);
        };
        let env = lamplight::environment::Environment::load(path, self.environment_intensity)?;
        for w in env.warnings() {
            eprintln!("warning: {w}");
        }
        Ok(Some(env.shared()))
    }
}

/// `--exposure`: an EV100 number or `auto`.
pub fn parse_exposure(s: &str) -> Result<Exposure, String> {
    Exposure::parse_ev100(s)
        .ok_or_else(|| format!("`{s}` is neither an EV100 number (e.g. 12.5) nor `auto`"))
}

/// `--tonemap`: a [`Tonemap`] name.
pub fn parse_tonemap(s: &str) -> Result<Tonemap, String> {
    Tonemap::parse(s).ok_or_else(|| {
        format!(
            "unknown tonemap `{s}`; one of: {} (none = clamp)",
            Tonemap::ALL.map(|t| t.name()).join(", ")
        )
    })
}

/// What `render` and `reference` do to a loaded scene before drawing it: pick the
/// camera, light a scene without lights with the default rig.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SceneDefaults {
    /// The scene's cameras, in file order.
    pub cameras: Vec<String>,
    /// The camera drawn from.
    pub camera: String,
    /// The scene has no camera: the view frames its bounds (`SceneCamera::framing`).
    pub default_camera: bool,
    /// The scene has no lights: the default rig lights it (`scene::DEFAULT_KEY_ILLUMINANCE`).
    pub default_lighting: bool,
}

impl SceneDefaults {
    pub fn apply(
        scene: &mut lamplight::scene::Scene,
        camera: Option<&str>,
        no_default_lights: bool,
        aspect: f32,
    ) -> Result<SceneDefaults, CliError> {
        let cameras = scene.cameras.iter().map(|c| c.name.clone()).collect();
        if let Some(sel) = camera {
            scene.select_camera(sel).map_err(CliError::Invalid)?;
        }
        let default_lighting = !no_default_lights && scene.add_default_lights();
        Ok(SceneDefaults {
            cameras,
            camera: scene.camera_for_aspect(aspect).name,
            default_camera: scene.cameras.is_empty(),
            default_lighting,
        })
    }

    /// The view's ambient under the default rig.
    pub fn ambient(&self, ambient: glam::Vec3) -> glam::Vec3 {
        if self.default_lighting {
            lamplight::scene::DEFAULT_AMBIENT
        } else {
            ambient
        }
    }
}

pub fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_and_bad_sizes_are_named() {
        assert_eq!(parse_size("1280x720"), Ok((1280, 720)));
        assert!(parse_size("1280").unwrap_err().contains("WIDTHxHEIGHT"));
        assert!(parse_size("0x10").unwrap_err().contains("outside"));
        assert!(
            parse_size("axb")
                .unwrap_err()
                .contains("not a whole number")
        );
    }

    #[test]
    fn median_of_odd_and_even() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}
