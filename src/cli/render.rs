//! `lamplight render`: a glTF scene, headless, to PNG and optional stats JSON.

use super::{CliError, SceneDefaults, median, parse_method, parse_size, parse_view};
use lamplight::ecs::{RenderOutput, SceneApp};
use lamplight::frame::{
    AaEdges, AntiAliasing, DebugView, LightingMethod, LightmapFilter, ShadowConfig, ShadowFilter,
    ShadowSettings, Transparency, ViewSettings,
};
use lamplight::render::{ExposureStats, FrameStats, GpuContext, HeadlessRenderer, ShadowMapStats};
use serde::Serialize;
use std::path::PathBuf;

/// What `render --probes` does with the file's reflection probes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ProbesMode {
    On,
    Off,
    Infinite,
    /// Captured at run time even where `--lightmaps` holds a baked cube.
    Capture,
}

#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    /// A .gltf or .glb file.
    pub scene: PathBuf,
    /// Output PNG.
    #[arg(long)]
    pub out: PathBuf,
    /// Output size.
    #[arg(long, default_value = "1280x720", value_parser = parse_size)]
    pub size: (u32, u32),
    /// final | albedo | normal | depth | material-id | light-heatmap | ao
    #[arg(long, default_value = "final", value_parser = parse_view)]
    pub view: DebugView,
    /// forward-naive | forward-lists | forward-multipass | deferred-naive | deferred-volumes |
    /// deferred-tiled | deferred-clustered | auto
    #[arg(long, default_value = "auto", value_parser = parse_method)]
    pub method: LightingMethod,
    /// Frames to time after warm-up; the stats report their median.
    #[arg(long, default_value_t = 1)]
    pub frames: u32,
    /// Frames rendered before timing starts.
    #[arg(long, default_value_t = 2)]
    pub warmup: u32,
    /// Write frame statistics as JSON.
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// Every light casts shadows with maps of this resolution (0: none do).
    #[arg(long, default_value_t = 0)]
    pub shadows: u32,
    /// off | hard | pcf | pcss | auto (PCSS for lights with a radius, else PCF)
    #[arg(long, default_value = "auto", value_parser = parse_shadow_filter)]
    pub shadow_filter: ShadowFilter,
    /// PCF taps (and PCSS's penumbra filter taps), 1..=64 [default: 16 for PCF, 8 for PCSS]
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub shadow_taps: Option<u32>,
    /// Draw every shadow map every frame instead of reusing unchanged ones.
    #[arg(long)]
    pub no_shadow_cache: bool,
    /// Every point light moves on its own orbit, 1/30 s of animation per frame (so every
    /// shadow map of theirs is drawn again each frame: the moving-lights cost).
    #[arg(long)]
    pub animate_lights: bool,
    /// Every instance not marked static (glTF node extras `lamplight_static`) moves on
    /// its own small circle, 1/30 s of animation per frame: the dynamic shadow casters.
    #[arg(long)]
    pub animate_dynamic: bool,
    /// The camera sways sideways and turns, 1/30 s of animation per frame: every frame
    /// is seen from a new place (what occlusion culling a moving view costs).
    #[arg(long)]
    pub animate_camera: bool,
    /// Draw a shadow map whose dynamic casters moved whole, instead of restoring its
    /// static casters' depth from the static-depth atlas and redrawing only the dynamic ones.
    #[arg(long)]
    pub no_static_shadow_cache: bool,
    /// A bake directory of this scene (`lamplight bake`): its static instances take their
    /// baked light from the lightmaps and are not lit again by the baked lights.
    #[arg(long)]
    pub lightmaps: Option<PathBuf>,
    /// With --lightmaps: take only its baked reflection probes, no lightmapped
    /// instances or baked lights (compares baked and captured probes alone).
    #[arg(long, requires = "lightmaps")]
    pub lightmaps_probes_only: bool,
    /// The file's reflection probes (glTF extras `lamplight_probe`): on (the cubes
    /// `--lightmaps` baked, else captured) | off (left out) | infinite (read as
    /// infinitely distant cubes: no parallax correction) | capture (captured at run
    /// time even where the bake holds a cube).
    #[arg(long, value_enum, default_value = "on")]
    pub probes: ProbesMode,
    /// How lightmaps are filtered: bilinear | bicubic (cubic B-spline, smoother).
    #[arg(long, default_value = "bilinear", value_parser = parse_lightmap_filter)]
    pub lightmap_filter: LightmapFilter,
    /// Do not compile the frame's pipelines before the first frame (to see what
    /// compiling on first use costs it).
    #[arg(long)]
    pub no_warm_up: bool,
    /// Forward methods shade materials at full precision instead of as the G-buffer
    /// stores them (what the G-buffer's encoding costs: compare with a deferred render)
    #[arg(long)]
    pub exact_surface: bool,
    /// Levels of detail in the G-buffer: on (each instance at the coarsest level whose
    /// projected error is under --lod-error pixels) | off (full detail)
    #[arg(long, default_value = "on", value_parser = parse_on_off, action = clap::ArgAction::Set)]
    pub lod: bool,
    /// Two-phase occlusion culling of the G-buffer's instances on the GPU (exact: last
    /// frame's visible instances are drawn first, the rest tested against their depth):
    /// on | off
    #[arg(long, default_value = "on", value_parser = parse_on_off, action = clap::ArgAction::Set)]
    pub occlusion: bool,
    /// The largest projected error, in pixels, of the level of detail an instance is
    /// drawn at
    #[arg(long, default_value_t = lamplight::frame::GeometrySettings::REDUCED.lod_error_px, value_parser = parse_pixels)]
    pub lod_error: f32,
    /// Draw every instance at this level of detail (0: full), whatever its size: to
    /// compare levels
    #[arg(long)]
    pub force_lod: Option<u32>,
    /// Write the last frame's graph (passes, resources, edges, dropped passes with
    /// their reasons) as Graphviz DOT: `dot -Tpng FILE -o graph.png` draws it.
    #[arg(long)]
    pub graph: Option<PathBuf>,
    /// Anti-aliasing of the display image: auto | off | fxaa | mlaa | smaa
    /// (auto: smaa on a hardware GPU, off on a CPU adapter; off under --ssaa)
    #[arg(long, default_value = "auto", value_parser = parse_aa)]
    pub aa: AntiAliasing,
    /// What MLAA's and SMAA's edge detection looks at: luma (display luma) | depth
    /// (depth steps: geometric edges only)
    #[arg(long, default_value = "luma", value_parser = parse_aa_edges)]
    pub aa_edges: AaEdges,
    /// Supersampling ground truth: render N (4, 16 or 64) samples per pixel on a grid,
    /// at sqrt(N) times the size, and box-filter down in linear light.
    #[arg(long, default_value_t = 1, value_parser = parse_ssaa)]
    pub ssaa: u32,
    /// How blended (alphaMode BLEND) surfaces are composited: sorted (back to front by
    /// instance) | oit (weighted blended order-independent transparency)
    #[arg(long, default_value = "sorted", value_parser = parse_transparency)]
    pub transparency: Transparency,
    #[command(flatten)]
    pub ao: super::AoArgs,
    #[command(flatten)]
    pub look: super::LookArgs,
}

fn parse_aa(s: &str) -> Result<AntiAliasing, String> {
    AntiAliasing::parse(s).ok_or_else(|| {
        format!(
            "unknown anti-aliasing `{s}`; one of: {}",
            AntiAliasing::ALL.map(|v| v.name()).join(", ")
        )
    })
}

fn parse_aa_edges(s: &str) -> Result<AaEdges, String> {
    AaEdges::parse(s).ok_or_else(|| {
        format!(
            "unknown edge detection `{s}`; one of: {}",
            AaEdges::ALL.map(|v| v.name()).join(", ")
        )
    })
}

fn parse_ssaa(s: &str) -> Result<u32, String> {
    match s.parse::<u32>() {
        Ok(n @ (1 | 4 | 16 | 64)) => Ok(n),
        _ => Err(format!(
            "--ssaa takes 1, 4, 16 or 64 (a square grid), not `{s}`"
        )),
    }
}

fn parse_shadow_filter(s: &str) -> Result<ShadowFilter, String> {
    ShadowFilter::parse(s).ok_or_else(|| {
        format!(
            "unknown shadow filter `{s}`; one of: {}",
            ShadowFilter::ALL.map(|v| v.name()).join(", ")
        )
    })
}

fn parse_transparency(s: &str) -> Result<Transparency, String> {
    Transparency::parse(s).ok_or_else(|| {
        format!(
            "unknown transparency mode `{s}`; one of: {}",
            Transparency::ALL.map(|v| v.name()).join(", ")
        )
    })
}

fn parse_pixels(s: &str) -> Result<f32, String> {
    match s.parse::<f32>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("`{s}` is not a positive number of pixels")),
    }
}

fn parse_on_off(s: &str) -> Result<bool, String> {
    match s {
        "on" => Ok(true),
        "off" => Ok(false),
        _ => Err(format!("`{s}` is not on or off")),
    }
}

fn parse_lightmap_filter(s: &str) -> Result<LightmapFilter, String> {
    match s {
        "bilinear" => Ok(LightmapFilter::Bilinear),
        "bicubic" => Ok(LightmapFilter::Bicubic),
        _ => Err(format!("`{s}` is not bilinear or bicubic")),
    }
}

#[derive(Serialize)]
struct LayoutEntry {
    target: &'static str,
    format: &'static str,
    bytes: u32,
}

#[derive(Serialize)]
struct PassSummary {
    name: &'static str,
    ran: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    reason: Option<String>,
    /// Median GPU time over the timed frames (timestamp queries).
    ms: Option<f64>,
}

#[derive(Serialize)]
struct RenderReport {
    adapter: String,
    scene: String,
    width: u32,
    height: u32,
    view: &'static str,
    anti_aliasing: &'static str,
    /// The ambient occlusion the frame ran (mode `off` also when the pass skipped).
    ambient_occlusion: lamplight::render::stats::AoStats,
    /// Samples per pixel the image was supersampled with (1: none).
    ssaa: u32,
    /// Cameras, the one drawn from, and whether the default camera or lights stood in.
    #[serde(flatten)]
    scene_defaults: SceneDefaults,
    /// The last frame's exposure (EV100, multiplier, mode) and tonemap.
    exposure: ExposureStats,
    tonemap: &'static str,
    /// The bake directory the frame was lit with.
    #[serde(skip_serializing_if = "Option::is_none")]
    lightmaps: Option<String>,
    /// Instances lit by a lightmap.
    lightmapped_instances: u32,
    /// Instances whose lightmap entry could not be used (lit as unbaked), and why.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    lightmaps_ignored: Vec<lamplight::render::stats::IgnoredLightmap>,
    gbuffer_bytes_per_pixel: u32,
    gbuffer_layout: Vec<LayoutEntry>,
    max_materials: usize,
    warmup_frames: u32,
    frames: u32,
    /// Median wall time per frame, from encoding to GPU completion.
    frame_ms: f64,
    frame_ms_min: f64,
    frame_ms_max: f64,
    passes: Vec<PassSummary>,
    draws: u32,
    instances_drawn: u32,
    instances_total: usize,
    triangles: u64,
    /// The G-buffer's levels of detail (instances and triangles per level) and
    /// occlusion culling (tested, culled, or why not) in the last frame.
    geometry: lamplight::render::geometry::GeometryStats,
    lights: u32,
    method: &'static str,
    method_reason: String,
    shader_specialisations: Vec<String>,
    /// The environment map (source, sizes, prefilter time), or why there is none.
    environment: lamplight::render::passes::environment::EnvironmentStats,
    /// The reflection probes of the last frame (captures happen in the warm-up frame
    /// and whenever their policy says).
    probes: lamplight::render::passes::probes::ProbeFrameStats,
    /// Pixel × light pairs the lighting evaluated (one extra, counted frame).
    light_evaluations: Option<u64>,
    /// Those inside the light's range.
    useful_light_evaluations: Option<u64>,
    /// The tiled or clustered light lists of the counted frame: pool, entries needed,
    /// overflowing lists.
    light_lists: Option<lamplight::render::LightListStats>,
    upload_bytes_first_frame: u64,
    upload_bytes_last_frame: u64,
    /// GPU memory of the view's targets, and of textures the pool keeps for reuse.
    target_bytes: u64,
    pool_bytes: u64,
    /// GPU memory of the material textures (mips included) and the time their mip
    /// chains and upload took at load.
    texture_bytes: u64,
    texture_upload_ms: f64,
    /// Problems met loading the scene (ignored optional extensions, ...).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    scene_warnings: Vec<String>,
    /// Where the frame draws materials otherwise than they ask (reduced textures).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    material_warnings: Vec<String>,
    /// Wall time of the warm-up that compiled the pipelines before the first frame
    /// (absent with `--no-warm-up`).
    warm_up_ms: Option<f64>,
    /// Wall times of the first and second frame (without a warm-up, the first also
    /// builds pipelines).
    first_frame_ms: f64,
    second_frame_ms: f64,
    /// Every shadow map: rendered, reused or skipped with the reason (first and last frame).
    shadow_maps_first_frame: Vec<ShadowMapStats>,
    shadow_maps_last_frame: Vec<ShadowMapStats>,
    /// The shadow atlas on the first and the last frame: pages, fill, resolutions, maps
    /// rendered and reused.
    shadow_atlas_first_frame: lamplight::render::ShadowAtlasStats,
    shadow_atlas_last_frame: lamplight::render::ShadowAtlasStats,
    /// The transparency pass of the last frame (light evaluations from the counted one).
    transparency: lamplight::render::stats::TransparencyStats,
}

pub fn run(a: RenderArgs) -> Result<(), CliError> {
    if a.frames == 0 {
        return Err(CliError::Invalid("--frames must be at least 1".into()));
    }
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
    let lightmaps = match &a.lightmaps {
        Some(dir) => {
            let mut l =
                lamplight::bake::load_frame_lightmaps(&scene, dir)?.with_filter(a.lightmap_filter);
            if a.lightmaps_probes_only {
                l = l.probes_only();
            }
            if a.probes == ProbesMode::Capture {
                std::sync::Arc::make_mut(&mut l.lightmaps).probes.clear();
            }
            Some(l)
        }
        None => None,
    };
    // After the lightmaps: the bake's hash covers the probes as the file has them.
    match a.probes {
        ProbesMode::On | ProbesMode::Capture => {}
        ProbesMode::Off => scene.probes.clear(),
        ProbesMode::Infinite => scene.probes.iter_mut().for_each(|p| p.parallax = false),
    }
    let environment = a.look.load_environment()?;
    let ctx = GpuContext::headless()?;
    // The same path a game takes: the plugin's systems extract the frame, its render system draws it.
    let k = a.ssaa.isqrt();
    let mut app = SceneApp::new(&scene, a.size.0 * k, a.size.1 * k);
    app.set_view_settings(ViewSettings {
        // The supersampled ground truth is not also post-processed.
        anti_aliasing: if a.ssaa > 1 && a.aa == AntiAliasing::Auto {
            AntiAliasing::Off
        } else {
            a.aa
        },
        aa_edges: a.aa_edges,
        debug_view: a.view,
        lighting: a.method,
        exact_surface: a.exact_surface,
        transparency: a.transparency,
        ambient_occlusion: a.ao.settings()?,
        geometry: lamplight::frame::GeometrySettings {
            lod: a.lod,
            occlusion: a.occlusion,
            force_lod: a.force_lod,
            lod_error_px: a.lod_error,
        },
        shadows: ShadowConfig {
            filter: a.shadow_filter,
            taps: a.shadow_taps,
            cache: !a.no_shadow_cache,
            static_cache: !a.no_static_shadow_cache,
            ..ShadowConfig::DEFAULT
        },
        ..app.view_settings()
    });
    let s = app.view_settings();
    app.set_view_settings(ViewSettings {
        exposure: scene.exposure_or(a.look.exposure),
        tonemap: a.look.tonemap,
        ambient: defaults.ambient(s.ambient),
        ..s
    });
    if a.shadows > 0 {
        app.set_shadows(Some(ShadowSettings::on(a.shadows)));
    }
    app.set_lightmaps(lightmaps.as_ref());
    app.set_environment(environment);
    if a.animate_lights {
        app.animate_point_lights();
    }
    if a.animate_dynamic {
        app.animate_dynamic_instances();
    }
    if a.animate_camera {
        app.animate_camera();
    }
    app.set_output(RenderOutput::Headless(Box::new(HeadlessRenderer::new(
        &ctx,
    ))));
    let (warm_up_ms, warm_up_upload, warm_up_textures_ms) = if a.no_warm_up {
        (None, 0, 0.0)
    } else {
        let t = std::time::Instant::now();
        let (bytes, textures_ms) = match app.warm_up() {
            Some(r) => {
                let r = r?;
                (r.upload_bytes, r.texture_upload_ms)
            }
            None => (0, 0.0),
        };
        (Some(t.elapsed().as_secs_f64() * 1e3), bytes, textures_ms)
    };
    let mut frame_index = 0u32;
    let mut next_frame = || -> Result<FrameStats, CliError> {
        if a.animate_lights || a.animate_dynamic || a.animate_camera {
            app.set_time(frame_index as f32 / 30.0);
            frame_index += 1;
        }
        app.update();
        let last = app.last_frame();
        if let Some(e) = &last.error {
            return Err(e.clone().into());
        }
        last.stats
            .clone()
            .ok_or_else(|| CliError::Invalid("the scene rendered no frame".into()))
    };
    let first = next_frame()?;
    for w in &first.material_warnings {
        eprintln!("warning: {w}");
    }
    let second = next_frame()?;
    for _ in 2..a.warmup {
        next_frame()?;
    }
    let timed: Vec<FrameStats> = (0..a.frames)
        .map(|_| next_frame())
        .collect::<Result<_, _>>()?;
    // One more frame with the light counters on (they cost time, so timed frames go without).
    let settings = app.view_settings();
    app.set_view_settings(ViewSettings {
        count_light_evaluations: true,
        ..settings
    });
    app.update();
    if let Some(e) = &app.last_frame().error {
        return Err(e.clone().into());
    }
    let counted = app
        .last_frame()
        .stats
        .clone()
        .ok_or_else(|| CliError::Invalid("the scene rendered no frame".into()))?;
    app.set_view_settings(settings);
    let instances_total = app.frame().map_or(0, |f| f.instances.len());
    let (image, dot) = match app.output_mut().as_deref() {
        Some(RenderOutput::Headless(r)) => {
            (r.read_image()?, r.renderer.graph().map(|g| g.to_dot()))
        }
        _ => unreachable!("a headless output was installed above"),
    };
    if let (Some(path), Some(dot)) = (&a.graph, dot) {
        lamplight::io::write_atomic(path, dot.as_bytes()).map_err(|source| CliError::Write {
            path: path.clone(),
            source,
        })?;
    }
    let image = if k > 1 {
        lamplight::metrics::box_downsample(&image, k)
    } else {
        image
    };
    lamplight::io::write_png(&a.out, &image).map_err(|source| CliError::Write {
        path: a.out.clone(),
        source,
    })?;

    let mut wall: Vec<f64> = timed.iter().map(|s| s.wall_ms).collect();
    let last = timed.last().expect("frames >= 1");
    for ig in &last.lightmaps_ignored {
        eprintln!(
            "warning: instance {} is lit live, not from lightmap entry {}: {}",
            ig.instance, ig.entry, ig.reason
        );
    }
    let passes = last
        .passes
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let mut ms: Vec<f64> = timed
                .iter()
                .filter_map(|s| s.passes.get(i).and_then(|q| q.ms))
                .collect();
            PassSummary {
                name: p.name,
                ran: p.ran,
                reason: p.reason.clone(),
                ms: (!ms.is_empty()).then(|| median(&mut ms)),
            }
        })
        .collect();
    let report = RenderReport {
        adapter: ctx.adapter_name(),
        scene: a.scene.display().to_string(),
        width: a.size.0,
        height: a.size.1,
        view: a.view.name(),
        anti_aliasing: a.aa.name(),
        ambient_occlusion: last.ambient_occlusion.clone(),
        ssaa: a.ssaa,
        scene_defaults: defaults,
        exposure: last.exposure.clone(),
        tonemap: last.tonemap,
        lightmaps: a.lightmaps.as_ref().map(|d| d.display().to_string()),
        lightmapped_instances: last.lightmapped_instances,
        lightmaps_ignored: last.lightmaps_ignored.clone(),
        gbuffer_bytes_per_pixel: last.gbuffer_bytes_per_pixel,
        gbuffer_layout: lamplight::render::gbuffer::LAYOUT
            .iter()
            .chain(
                lamplight::render::gbuffer::LAYOUT_LIGHTMAPS
                    .iter()
                    .filter(|_| lightmaps.is_some()),
            )
            .map(|&(target, format, bytes)| LayoutEntry {
                target,
                format,
                bytes,
            })
            .collect(),
        max_materials: lamplight::render::gbuffer::MAX_MATERIALS,
        warmup_frames: a.warmup,
        frames: a.frames,
        frame_ms_min: wall.iter().copied().fold(f64::INFINITY, f64::min),
        frame_ms_max: wall.iter().copied().fold(0.0, f64::max),
        frame_ms: median(&mut wall),
        passes,
        draws: last.draws,
        instances_drawn: last.instances_drawn,
        instances_total,
        triangles: last.triangles,
        geometry: last.geometry.clone(),
        lights: last.lights,
        method: last.method,
        method_reason: last.method_reason.clone(),
        shader_specialisations: last.shader_specialisations.clone(),
        environment: last.environment.clone(),
        probes: last.probes.clone(),
        light_evaluations: counted.light_evaluations,
        useful_light_evaluations: counted.useful_light_evaluations,
        light_lists: counted.light_lists.clone(),
        // The warm-up uploads the scene, on the first frame's behalf.
        upload_bytes_first_frame: warm_up_upload + first.upload_bytes,
        upload_bytes_last_frame: last.upload_bytes,
        target_bytes: last.target_bytes,
        pool_bytes: last.pool_bytes,
        texture_bytes: last.texture_bytes,
        texture_upload_ms: warm_up_textures_ms + first.texture_upload_ms,
        scene_warnings: scene.warnings.clone(),
        material_warnings: last.material_warnings.clone(),
        warm_up_ms,
        first_frame_ms: first.wall_ms,
        second_frame_ms: second.wall_ms,
        shadow_maps_first_frame: first.shadow_maps.clone(),
        shadow_maps_last_frame: last.shadow_maps.clone(),
        shadow_atlas_first_frame: first.shadow_atlas.clone(),
        shadow_atlas_last_frame: last.shadow_atlas.clone(),
        transparency: lamplight::render::stats::TransparencyStats {
            light_evaluations: counted.transparency.light_evaluations,
            useful_light_evaluations: counted.transparency.useful_light_evaluations,
            ..last.transparency.clone()
        },
    };
    let evals = match (report.light_evaluations, report.useful_light_evaluations) {
        (Some(e), Some(u)) => format!(
            ", {:.1} M light evaluations, {:.0}% useful",
            e as f64 / 1e6,
            100.0 * u as f64 / e.max(1) as f64
        ),
        _ => String::new(),
    };
    let exposure = match report.exposure.ev100 {
        Some(ev) => format!(", EV100 {ev:.2} ({})", report.exposure.mode),
        None => String::new(),
    };
    println!(
        "{}: {}x{} `{}` via {} on {}: median {:.2} ms over {} frames ({} draws, {} lights{evals}{exposure}) -> {}",
        a.scene.display(),
        a.size.0,
        a.size.1,
        a.view.name(),
        report.method,
        report.adapter,
        report.frame_ms,
        a.frames,
        report.draws,
        report.lights,
        a.out.display()
    );
    if let Some(path) = &a.stats {
        let json = serde_json::to_vec_pretty(&report).expect("report serialises");
        lamplight::io::write_atomic(path, &json).map_err(|source| CliError::Write {
            path: path.clone(),
            source,
        })?;
    }
    Ok(())
}
