//! `lamplight reference`: a glTF scene ray traced on the CPU to an HDR EXR.

use super::{CliError, SceneDefaults, parse_size};
use lamplight::frame::{FrameData, ViewSettings};
use lamplight::reference::{Effects, ReferenceSettings, render_reference_in};
use lamplight::trace::TraceScene;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct ReferenceArgs {
    /// A .gltf or .glb file.
    pub scene: PathBuf,
    /// Output: `.exr`, linear radiance before exposure like the GPU's HDR target, or
    /// `.png`, the exposed and tonemapped display image.
    #[arg(long)]
    pub out: PathBuf,
    /// Samples per pixel.
    #[arg(long, default_value_t = 1)]
    pub spp: u32,
    /// Random seed; the same seed gives the same image.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output size.
    #[arg(long, default_value = "1280x720", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Comma-separated: shadows, area, ao=RADIUS, reflections, gi=BOUNCES (default: none,
    /// which matches the GPU renderer).
    #[arg(long, default_value = "none", value_parser = Effects::parse)]
    pub effects: Effects,
    /// Jitter samples within each pixel (antialiasing) instead of using its centre.
    #[arg(long)]
    pub jitter: bool,
    /// Find the environment only through BRDF-sampled rays: no luminance-importance
    /// sampling of the map and no MIS (for measuring what they save).
    #[arg(long)]
    pub no_environment_sampling: bool,
    /// Also write the tonemapped image as PNG (the GPU's exposure and tonemap).
    #[arg(long)]
    pub preview: Option<PathBuf>,
    /// An arbitrary output variable instead of radiance: `ao`, the ambient occlusion of
    /// each pixel's centre within `--ao-radius` (the definition on
    /// `frame::AmbientOcclusion`), `--spp` cosine-weighted rays each, as grey (a PNG
    /// stores visibility × 255 as `render --view ao` does; an EXR the value). 0 where no
    /// surface is seen.
    #[arg(long, value_parser = ["ao"])]
    pub aov: Option<String>,
    /// The radius of `--aov ao`, metres.
    #[arg(long, default_value_t = lamplight::frame::AmbientOcclusion::DEFAULT.radius, allow_negative_numbers = true)]
    pub ao_radius: f32,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// As `render`; the exposure and tonemap are the preview's (auto exposure meters
    /// this image with the GPU's formula).
    #[command(flatten)]
    pub look: super::LookArgs,
}

pub fn run(a: ReferenceArgs) -> Result<(), CliError> {
    let mut scene = lamplight::scene::load_gltf(&a.scene).map_err(|source| CliError::Scene {
        path: a.scene.clone(),
        source,
    })?;
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    let defaults = SceneDefaults::apply(
        &mut scene,
        a.look.camera.as_deref(),
        a.look.no_default_lights,
        a.size.0 as f32 / a.size.1.max(1) as f32,
    )?;
    // The same view settings `render` gives the ECS camera.
    let base = ViewSettings::default();
    let view = ViewSettings {
        exposure: scene.exposure_or(a.look.exposure),
        tonemap: a.look.tonemap,
        ambient: defaults.ambient(base.ambient),
        ..base
    };
    let frame = FrameData::from_scene(&scene, a.size.0, a.size.1, view)
        .with_environment(a.look.load_environment()?);
    let settings = ReferenceSettings {
        spp: a.spp,
        seed: a.seed,
        effects: a.effects,
        pixel_jitter: a.jitter,
        diffuse_only: false,
        environment_sampling: !a.no_environment_sampling,
    };
    if a.effects.indirect_bounces > 0 && a.effects.ambient_occlusion.is_some() {
        eprintln!("note: ao has no effect with gi > 0 (the paths gather the occluded ambient)");
    }
    let png_out = match a.out.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("png") => true,
        Some(e) if e.eq_ignore_ascii_case("exr") => false,
        _ => {
            return Err(CliError::Invalid(format!(
                "--out {}: use .exr (linear radiance) or .png (the display image)",
                a.out.display()
            )));
        }
    };
    let trace = TraceScene::build(&frame);
    if a.aov.is_some() {
        return write_ao_aov(&a, &trace, &frame);
    }
    let (hdr, stats) = render_reference_in(&trace, &frame, &settings, !a.quiet)
        .map_err(|e| CliError::Invalid(e.to_string()))?;
    // Auto exposure meters the reference's own HDR image with the GPU's formula.
    let s = &frame.view.settings;
    let display = || hdr.to_display_with(s.exposure.multiplier_for(&hdr), s.tonemap);
    let write_png = |path: &PathBuf| {
        lamplight::io::write_png(path, &display()).map_err(|source| CliError::Write {
            path: path.clone(),
            source,
        })
    };
    if png_out {
        write_png(&a.out)?;
    } else {
        hdr.save_exr(&a.out)
            .map_err(|e| CliError::Invalid(e.to_string()))?;
    }
    if let Some(path) = &a.preview {
        write_png(path)?;
    }
    let secs = stats.render.as_secs_f64();
    println!(
        "{}: {}x{} reference, {} spp, effects {}: BVH {} triangles in {:.1} ms, render {:.2} s ({:.2} M ray queries/s with shading, {} threads){} -> {}",
        a.scene.display(),
        a.size.0,
        a.size.1,
        stats.spp,
        a.effects,
        stats.triangles,
        trace.build_time().as_secs_f64() * 1e3,
        secs,
        stats.rays as f64 / secs.max(1e-9) / 1e6,
        rayon::current_num_threads(),
        if stats.non_finite_samples > 0 {
            format!(", {} non-finite samples dropped", stats.non_finite_samples)
        } else {
            String::new()
        },
        a.out.display()
    );
    Ok(())
}

/// `--aov ao`: the AO image, grey, to PNG or EXR.
fn write_ao_aov(a: &ReferenceArgs, trace: &TraceScene, frame: &FrameData) -> Result<(), CliError> {
    let t = std::time::Instant::now();
    let ao = lamplight::reference::render_ao_aov(trace, frame, a.ao_radius, a.spp, a.seed)
        .map_err(|e| CliError::Invalid(e.to_string()))?;
    let (w, h) = a.size;
    let is_exr = a
        .out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("exr"));
    if is_exr {
        let img = lamplight::hdr::HdrImage {
            width: w,
            height: h,
            pixels: ao.iter().map(|&v| [v; 3]).collect(),
        };
        img.save_exr(&a.out)
            .map_err(|e| CliError::Invalid(e.to_string()))?;
    } else {
        let img = image::RgbaImage::from_fn(w, h, |x, y| {
            let v = (ao[(y * w + x) as usize].clamp(0.0, 1.0) * 255.0).round() as u8;
            image::Rgba([v, v, v, 255])
        });
        lamplight::io::write_png(&a.out, &img).map_err(|source| CliError::Write {
            path: a.out.clone(),
            source,
        })?;
    }
    println!(
        "{}: {}x{} ambient occlusion AOV, radius {} m, {} rays per pixel: {:.2} s -> {}",
        a.scene.display(),
        w,
        h,
        a.ao_radius,
        a.spp,
        t.elapsed().as_secs_f64(),
        a.out.display()
    );
    Ok(())
}
