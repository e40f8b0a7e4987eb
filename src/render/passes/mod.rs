//! One file per pass. A pass owns its pipelines, built once; its `run` takes the
//! resources it reads and the target it writes.

pub mod accumulate;
pub mod antialias;
pub mod auto_exposure;
pub mod clustered;
pub mod debug_view;
pub mod environment;
pub mod forward;
pub mod forward_lists;
pub mod gbuffer;
pub mod hud;
pub mod lighting;
pub mod multipass;
pub mod nonfinite_count;
pub mod occlusion;
pub mod probes;
pub mod shadow_stencil;
pub mod shadows;
pub mod ssao;
pub mod tonemap;
pub mod transparent;
pub mod volumes;

use super::counters::LightCounters;
use super::scene_gpu::SceneGpu;
use super::shader_lib::{ShaderVariant, create_module};
use super::targets::{FrameTargets, HDR_FORMAT};
use std::collections::HashMap;

/// The lighting shader flags, one bit each in this order:
/// - `COUNT`: light-evaluation counters; `HEATMAP`: the heat-map output;
/// - `SHADOWS`: shadow-map lookups;
/// - `LIGHT_UBO`: per-light shading data from the uniform light table (frames with at
///   most [`LIGHT_UBO_CAPACITY`] lights) instead of the storage buffer. SIMD drivers
///   gather uniform-buffer elements about twice as fast: storage-buffer loads go lane
///   by lane with a bounds check each;
/// - `LIGHT_WINDOWS`: tiled and clustered shading of frames with more lights than the
///   uniform table holds, up to [`LIGHT_WINDOWS_MAX`] tables' worth: each list is split
///   by window of [`LIGHT_UBO_CAPACITY`] lights, and each window's lights are read from
///   its own uniform binding (the storage buffer's loads cost several times more);
/// - `POINT_LIGHTS_ONLY`: no spot or directional code, for frames without such lights.
///   Drivers that run both sides of a branch (lavapipe) otherwise pay for the cone
///   test and its loads on every light;
/// - `NO_LIGHTS`: no light loop at all, for frames without lights. lavapipe runs a
///   loop's first iteration even when no pixel enters it, which for the every-light
///   loop is four masked light evaluations per pixel.
/// - `ENVIRONMENT`: image-based light and the sky from the frame's environment map
///   (`common/environment.wgsl`); frames without one build none of that code.
/// - `PROBES`: image-based light from the frame's reflection probes
///   (`common/probes.wgsl`); frames without probes build none of that code.
/// - `SHADOW_UBO`: with `SHADOWS` and `LIGHT_UBO`, the shadow tables (each light's
///   entry, each map's) read from up to [`SHADOW_TABLE_WINDOWS`] uniform bindings of
///   64 KiB instead of the storage buffers, whose lane-by-lane loads made most of a
///   cached shadowed frame's cost (BENCHMARKS.md, issue 24 item 1). Frames whose
///   tables do not fit, or devices that cannot bind the extra uniform buffers, keep the
///   storage path.
/// - `SHADOW_WINDOWS`: with `SHADOW_UBO`, the maps take more than the first window, so
///   each map is loaded from every window and the pixel keeps its own (WGSL cannot
///   index bindings). A flag, not a uniform branch: lavapipe runs a uniform branch's
///   loads too, which cost one-window frames (arena_64) a quarter of their lighting
///   pass.
/// - `PROBE_LOOP`: with `PROBES`, more than one probe: the shader loops over the probe
///   table's count. Without it the one probe's code is straight-line (a constant count
///   the compiler unrolls): lavapipe spent about 40 ms more of a 720p frame on the loop
///   over a uniform count of one than on the same code unrolled.
/// - `PROBES_COVER`: with `PROBES` and `ENVIRONMENT`, one probe's weight is 1 on every
///   visible instance ([`probes::ProbeFrameStats::covered_by`]), so no pixel needs the
///   environment's specular fallback and its cube read (15 ms of a 720p frame on
///   lavapipe, which runs a branch's code whatever its condition) is compiled out.
pub const LIGHTING_FLAG_BITS: [&str; 13] = [
    "COUNT",
    "HEATMAP",
    "SHADOWS",
    "LIGHT_UBO",
    "POINT_LIGHTS_ONLY",
    "NO_LIGHTS",
    "ENVIRONMENT",
    "PROBES",
    "LIGHT_WINDOWS",
    "SHADOW_UBO",
    "SHADOW_WINDOWS",
    "PROBE_LOOP",
    "PROBES_COVER",
];

/// The variant key of the lighting shaders: one bit per [`LIGHTING_FLAG_BITS`] name,
/// in that order.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct LightingFlags(u16);

impl LightingFlags {
    pub const COUNT: LightingFlags = LightingFlags(1);
    pub const HEATMAP: LightingFlags = LightingFlags(1 << 1);
    pub const SHADOWS: LightingFlags = LightingFlags(1 << 2);
    pub const LIGHT_UBO: LightingFlags = LightingFlags(1 << 3);
    pub const POINT_LIGHTS_ONLY: LightingFlags = LightingFlags(1 << 4);
    pub const NO_LIGHTS: LightingFlags = LightingFlags(1 << 5);
    pub const ENVIRONMENT: LightingFlags = LightingFlags(1 << 6);
    pub const PROBES: LightingFlags = LightingFlags(1 << 7);
    pub const LIGHT_WINDOWS: LightingFlags = LightingFlags(1 << 8);
    pub const SHADOW_UBO: LightingFlags = LightingFlags(1 << 9);
    pub const SHADOW_WINDOWS: LightingFlags = LightingFlags(1 << 10);
    pub const PROBE_LOOP: LightingFlags = LightingFlags(1 << 11);
    pub const PROBES_COVER: LightingFlags = LightingFlags(1 << 12);

    /// `self` with `flag` set when `on`.
    pub const fn with(self, flag: LightingFlags, on: bool) -> LightingFlags {
        if on {
            LightingFlags(self.0 | flag.0)
        } else {
            self
        }
    }

    pub const fn contains(self, flag: LightingFlags) -> bool {
        self.0 & flag.0 == flag.0
    }

    /// The `#if` names the shaders see.
    pub fn names(self) -> &'static [&'static str] {
        lighting_flag_sets(None)[self.0 as usize]
    }
}

/// Lights the uniform light table holds: 64 bytes each in a 64 KiB buffer (the
/// guaranteed uniform binding size).
pub const LIGHT_UBO_CAPACITY: usize = 1024;

/// Uniform light windows of [`LIGHT_UBO_CAPACITY`] lights each (`LIGHT_WINDOWS`): frames
/// with up to this many tables' worth of lights shade light lists from uniform
/// bindings (`shaders/common/packed_lists.wgsl`).
pub const LIGHT_WINDOWS_MAX: usize = 8;

/// The shadow tables' uniform windows (`SHADOW_UBO`): 64 KiB each, 4096 rows of 16
/// bytes. Window 0 starts with each light's entry (2 rows), then come the maps, 7 rows
/// each, never across two windows ([`shadows::ShadowPlan::uniform_table`]). Three
/// windows hold 256 lights and 1681 maps, or 1024 lights and 1462.
pub const SHADOW_TABLE_WINDOWS: usize = 3;
/// Rows of 16 bytes in one shadow-table window.
pub const SHADOW_WINDOW_ROWS: usize = 4096;
/// Uniform buffers a fragment stage binds with the shadow tables: the light-list
/// shading's 12 (view, light table, environment, probes, materials, 7 light windows)
/// plus [`SHADOW_TABLE_WINDOWS`]. Devices that allow fewer keep the storage path.
pub const UNIFORM_BUFFERS_WITH_SHADOW_TABLES: u32 = 12 + SHADOW_TABLE_WINDOWS as u32;

/// Whether a frame can ask for the [`LIGHTING_FLAG_BITS`] combination `bits`:
/// `LIGHT_WINDOWS` is chosen only when the lights overflow the uniform table, so never
/// with `LIGHT_UBO` or `NO_LIGHTS`; `SHADOW_UBO` only with `SHADOWS` and `LIGHT_UBO`,
/// `SHADOW_WINDOWS` only with `SHADOW_UBO`, `PROBE_LOOP` only with `PROBES`,
/// `PROBES_COVER` only with `PROBES` and `ENVIRONMENT`.
/// The shader validation skips the others.
pub fn lighting_flags_possible(bits: usize) -> bool {
    use LightingFlags as F;
    let has = |f: LightingFlags| bits & f.0 as usize != 0;
    let implies = |a: bool, b: bool| !a || b;
    implies(
        has(F::LIGHT_WINDOWS),
        !has(F::LIGHT_UBO) && !has(F::NO_LIGHTS),
    ) && implies(has(F::SHADOW_UBO), has(F::SHADOWS) && has(F::LIGHT_UBO))
        && implies(has(F::SHADOW_WINDOWS), has(F::SHADOW_UBO))
        && implies(has(F::PROBE_LOOP), has(F::PROBES))
        && implies(has(F::PROBES_COVER), has(F::PROBES) && has(F::ENVIRONMENT))
}

/// Every combination of [`LIGHTING_FLAG_BITS`], indexed by its bits, each followed by
/// `extra` (`LIGHTMAPS`, a forward-lists variant) when given. Built once per `extra`.
pub fn lighting_flag_sets(extra: Option<&'static str>) -> &'static [&'static [&'static str]] {
    use std::sync::{Mutex, OnceLock};
    type Table = &'static [&'static [&'static str]];
    static TABLES: OnceLock<Mutex<HashMap<Option<&'static str>, Table>>> = OnceLock::new();
    let mut tables = TABLES
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    tables.entry(extra).or_insert_with(|| {
        let sets: Vec<&'static [&'static str]> = (0..1usize << LIGHTING_FLAG_BITS.len())
            .map(|bits| {
                let mut v: Vec<&'static str> = LIGHTING_FLAG_BITS
                    .iter()
                    .enumerate()
                    .filter(|(b, _)| bits >> b & 1 == 1)
                    .map(|(_, name)| *name)
                    .collect();
                v.extend(extra);
                &*Box::leak(v.into_boxed_slice())
            })
            .collect();
        Box::leak(sets.into_boxed_slice())
    })
}

/// The deferred lighting shaders that also come with `LIGHTMAPS` (every
/// [`lighting_flag_sets`] combination plus it): they read the G-buffer's baked target.
pub const LIGHTMAP_SHADERS: [&str; 4] = [
    "lighting/deferred.wgsl",
    "lighting/tiled_shade.wgsl",
    "lighting/clustered.wgsl",
    "lighting/volumes.wgsl",
];

/// `flags` (from [`LightingFlags::names`]) with `LIGHTMAPS` added; anything else comes back
/// unchanged, which `tests/shaders.rs` would catch.
pub fn with_lightmaps(flags: &'static [&'static str]) -> &'static [&'static str] {
    lighting_flag_sets(None)
        .iter()
        .position(|f| *f == flags)
        .map_or(flags, |i| lighting_flag_sets(Some("LIGHTMAPS"))[i])
}

/// `flags` followed by `extra`, as one interned slice (shader variants are keyed by
/// `&'static` flag lists).
pub fn with_flags(
    flags: &'static [&'static str],
    extra: &[&'static str],
) -> &'static [&'static str] {
    use std::sync::{Mutex, OnceLock};
    if extra.is_empty() {
        return flags;
    }
    static SETS: OnceLock<Mutex<HashMap<Vec<&'static str>, &'static [&'static str]>>> =
        OnceLock::new();
    let key: Vec<&'static str> = flags.iter().chain(extra).copied().collect();
    let mut sets = SETS
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    sets.entry(key.clone())
        .or_insert_with(|| Box::leak(key.into_boxed_slice()))
}

/// The flags an instance pipeline adds for draws of each material kind, by
/// [`kind_index`]: none for untextured materials, `MAPS` for textured ones, and
/// `ALPHA_MASK` too for alpha-tested ones.
pub const KIND_FLAGS: [&[&str]; 3] = [&[], &["MAPS"], &["MAPS", "ALPHA_MASK"]];

/// Which of [`KIND_FLAGS`] draws of `kind` use.
pub fn kind_index(kind: crate::render::scene_gpu::MaterialKind) -> usize {
    match (kind.maps, kind.masked) {
        (false, _) => 0,
        (true, false) => 1,
        (true, true) => 2,
    }
}

/// `flags` without `SHADOWS` (and `SHADOW_UBO`, `SHADOW_WINDOWS`): the variant for pixels no
/// shadow-mapped light reaches.
pub fn without_shadows(flags: &'static [&'static str]) -> &'static [&'static str] {
    let rest: Vec<&str> = flags
        .iter()
        .copied()
        .filter(|f| !matches!(*f, "SHADOWS" | "SHADOW_UBO" | "SHADOW_WINDOWS"))
        .collect();
    [None, Some("LIGHTMAPS")]
        .into_iter()
        .flat_map(lighting_flag_sets)
        .find(|set| ***set == *rest)
        .copied()
        .unwrap_or(flags)
}

/// Pipelines built on first use, one per flag combination.
#[derive(Debug)]
pub struct Variants<P> {
    built: HashMap<&'static [&'static str], P>,
}

impl<P> Default for Variants<P> {
    fn default() -> Self {
        Variants {
            built: HashMap::new(),
        }
    }
}

impl<P> Variants<P> {
    pub fn get(
        &mut self,
        flags: &'static [&'static str],
        build: impl FnOnce(&'static [&'static str]) -> P,
    ) -> &P {
        self.built.entry(flags).or_insert_with(|| build(flags))
    }

    /// A variant [`Variants::get`] built before.
    pub fn built(&self, flags: &'static [&'static str]) -> &P {
        &self.built[flags]
    }
}

/// Layout entries 0..=5, 8 and 10..=12 shared by every deferred lighting method: the G-buffer
/// (10: its surface target), the material table, the lights, the counters, and (8) the
/// G-buffer's baked target, which
/// only `LIGHTMAPS` variants read (a 1×1 placeholder is bound otherwise), 11 emission
/// and 12 ambient occlusion (placeholders when the frame has none).
pub(crate) fn deferred_entries(visibility: wgpu::ShaderStages) -> Vec<wgpu::BindGroupLayoutEntry> {
    let mut e: Vec<wgpu::BindGroupLayoutEntry> = gbuffer_read_entries().into();
    for t in &mut e {
        t.visibility = visibility;
    }
    let mut materials = uniform_entry(3);
    materials.visibility = visibility;
    e.push(materials);
    e.push(storage_entry(4, visibility));
    e.push(storage_rw_entry(5, visibility));
    let mut baked = texture_entry(8, wgpu::TextureSampleType::Float { filterable: false });
    baked.visibility = visibility;
    e.push(baked);
    for binding in [10, 11, 12] {
        let mut t = texture_entry(
            binding,
            wgpu::TextureSampleType::Float { filterable: false },
        );
        t.visibility = visibility;
        e.push(t);
    }
    e
}

pub(crate) fn deferred_bindings<'a>(
    targets: &'a FrameTargets,
    scene: &'a SceneGpu,
    counters: &'a LightCounters,
) -> Vec<wgpu::BindGroupEntry<'a>> {
    let tv = wgpu::BindingResource::TextureView;
    vec![
        wgpu::BindGroupEntry {
            binding: 0,
            resource: tv(&targets.albedo.view),
        },
        wgpu::BindGroupEntry {
            binding: 1,
            resource: tv(&targets.normal_material.view),
        },
        wgpu::BindGroupEntry {
            binding: 2,
            resource: tv(&targets.depth.view),
        },
        wgpu::BindGroupEntry {
            binding: 3,
            resource: scene.material_uniform_binding(),
        },
        wgpu::BindGroupEntry {
            binding: 4,
            resource: scene.lights.buffer.as_entire_binding(),
        },
        wgpu::BindGroupEntry {
            binding: 5,
            resource: counters.buffer.as_entire_binding(),
        },
        wgpu::BindGroupEntry {
            binding: 8,
            resource: tv(targets.baked_view()),
        },
        wgpu::BindGroupEntry {
            binding: 10,
            resource: tv(&targets.surface.view),
        },
        wgpu::BindGroupEntry {
            binding: 11,
            resource: tv(targets.emission_view()),
        },
        wgpu::BindGroupEntry {
            binding: 12,
            resource: tv(targets.ao_view()),
        },
    ]
}

/// A bind group entry for the whole of `buffer`.
pub(crate) fn buffer_entry(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: buffer.as_entire_binding(),
    }
}

pub(crate) fn storage_rw_entry(
    binding: u32,
    visibility: wgpu::ShaderStages,
) -> wgpu::BindGroupLayoutEntry {
    storage_buffer_entry(binding, visibility, false)
}

/// A pipeline layout over `layouts` as groups 0, 1, ...
pub(crate) fn pipeline_layout(
    device: &wgpu::Device,
    label: &str,
    layouts: &[&wgpu::BindGroupLayout],
) -> wgpu::PipelineLayout {
    let layouts: Vec<Option<&wgpu::BindGroupLayout>> = layouts.iter().map(|l| Some(*l)).collect();
    device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: &layouts,
        immediate_size: 0,
    })
}

/// A depth attachment cleared to 0 (reverse-Z: infinitely far) and stored.
pub(crate) fn cleared_depth(
    view: &wgpu::TextureView,
) -> wgpu::RenderPassDepthStencilAttachment<'_> {
    wgpu::RenderPassDepthStencilAttachment {
        view,
        depth_ops: Some(wgpu::Operations {
            load: wgpu::LoadOp::Clear(0.0),
            store: wgpu::StoreOp::Store,
        }),
        stencil_ops: None,
    }
}

pub(crate) fn compute_pipeline(
    device: &wgpu::Device,
    variant: &ShaderVariant,
    layouts: &[&wgpu::BindGroupLayout],
) -> wgpu::ComputePipeline {
    let module = create_module(device, variant);
    let layout = pipeline_layout(device, variant.path, layouts);
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(variant.path),
        layout: Some(&layout),
        module: &module,
        entry_point: Some("cs"),
        compilation_options: Default::default(),
        cache: None,
    })
}

pub(crate) fn uniform_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::VERTEX_FRAGMENT | wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

pub(crate) fn storage_entry(
    binding: u32,
    visibility: wgpu::ShaderStages,
) -> wgpu::BindGroupLayoutEntry {
    storage_buffer_entry(binding, visibility, true)
}

fn storage_buffer_entry(
    binding: u32,
    visibility: wgpu::ShaderStages,
    read_only: bool,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

pub(crate) fn texture_entry(
    binding: u32,
    sample_type: wgpu::TextureSampleType,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT | wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Texture {
            sample_type,
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        count: None,
    }
}

/// The G-buffer's three textures as the lighting and debug passes read them.
pub(crate) fn gbuffer_read_entries() -> [wgpu::BindGroupLayoutEntry; 3] {
    [
        texture_entry(0, wgpu::TextureSampleType::Float { filterable: false }),
        texture_entry(1, wgpu::TextureSampleType::Uint),
        texture_entry(2, wgpu::TextureSampleType::Float { filterable: false }),
    ]
}

/// A full-screen-triangle pipeline writing one colour target.
pub(crate) fn fullscreen_pipeline(
    device: &wgpu::Device,
    variant: &ShaderVariant,
    layouts: &[&wgpu::BindGroupLayout],
    format: wgpu::TextureFormat,
) -> wgpu::RenderPipeline {
    every_pixel_pipeline(device, variant, layouts, format, false)
}

/// [`fullscreen_pipeline`] for a pass writing the display output: its shader's
/// `ENCODE_SRGB` (common/view.wgsl) is set when `format` does not encode sRGB itself.
pub(crate) fn display_pipeline(
    device: &wgpu::Device,
    variant: &ShaderVariant,
    layouts: &[&wgpu::BindGroupLayout],
    format: wgpu::TextureFormat,
) -> wgpu::RenderPipeline {
    every_pixel_pipeline(device, variant, layouts, format, true)
}

/// Entry point `fs` on every pixel.
fn every_pixel_pipeline(
    device: &wgpu::Device,
    variant: &ShaderVariant,
    layouts: &[&wgpu::BindGroupLayout],
    format: wgpu::TextureFormat,
    display: bool,
) -> wgpu::RenderPipeline {
    let (entry, test) = ("fs", PixelTest::Every);
    fullscreen_pipeline_entry(device, variant, layouts, format, entry, test, display)
}

/// A full-screen draw of `entry` on the pixels no geometry covered (depth still at its
/// cleared 0): the forward methods' sky.
pub(crate) fn sky_pipeline(
    device: &wgpu::Device,
    variant: &ShaderVariant,
    layouts: &[&wgpu::BindGroupLayout],
    format: wgpu::TextureFormat,
    entry: &str,
) -> wgpu::RenderPipeline {
    fullscreen_pipeline_entry(
        device,
        variant,
        layouts,
        format,
        entry,
        PixelTest::Sky,
        false,
    )
}

/// Which pixels a full-screen draw runs its fragment shader on, decided by a test
/// before the shader (its entry points force early tests).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum PixelTest {
    Every,
    /// Where the shadow stencil equals the draw's reference.
    Stencil,
    /// Where the G-buffer holds geometry: the triangle, at depth 0, passes `Less`
    /// wherever the depth is above its cleared 0 (reverse-Z).
    Geometry,
    /// Where it holds none: depth `Equal` to the cleared 0.
    Sky,
}

impl PixelTest {
    fn state(self) -> Option<wgpu::DepthStencilState> {
        let depth = |compare| wgpu::DepthStencilState {
            format: crate::render::gbuffer::DEPTH_FORMAT,
            depth_write_enabled: Some(false),
            depth_compare: Some(compare),
            stencil: wgpu::StencilState::default(),
            bias: wgpu::DepthBiasState::default(),
        };
        match self {
            PixelTest::Every => None,
            PixelTest::Stencil => Some(shadow_stencil::stencil_equal()),
            PixelTest::Geometry => Some(depth(wgpu::CompareFunction::Less)),
            PixelTest::Sky => Some(depth(wgpu::CompareFunction::Equal)),
        }
    }
}

/// [`fullscreen_pipeline`] with fragment entry point `entry`, behind `test`, and
/// [`display_pipeline`]'s constant when `display` is set.
fn fullscreen_pipeline_entry(
    device: &wgpu::Device,
    variant: &ShaderVariant,
    layouts: &[&wgpu::BindGroupLayout],
    format: wgpu::TextureFormat,
    entry: &str,
    test: PixelTest,
    display: bool,
) -> wgpu::RenderPipeline {
    let encode_srgb = [encode_srgb_constant(format)];
    let constants: &[(&str, f64)] = if display { &encode_srgb } else { &[] };
    fullscreen_pipeline_with(
        device,
        variant,
        layouts,
        format,
        entry,
        test.state(),
        constants,
    )
}

/// The display shaders' `ENCODE_SRGB`: 1 where the target stores linear values.
fn encode_srgb_constant(format: wgpu::TextureFormat) -> (&'static str, f64) {
    ("ENCODE_SRGB", if format.is_srgb() { 0.0 } else { 1.0 })
}

/// A full-screen triangle's pipeline: fragment entry `entry` writing `format`, behind
/// `depth_stencil`, with pipeline-overridable `constants`.
pub(crate) fn fullscreen_pipeline_with(
    device: &wgpu::Device,
    variant: &ShaderVariant,
    layouts: &[&wgpu::BindGroupLayout],
    format: wgpu::TextureFormat,
    entry: &str,
    depth_stencil: Option<wgpu::DepthStencilState>,
    constants: &[(&str, f64)],
) -> wgpu::RenderPipeline {
    let module = create_module(device, variant);
    let layout = pipeline_layout(device, variant.path, layouts);
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(variant.path),
        layout: Some(&layout),
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("fullscreen_vs"),
            compilation_options: Default::default(),
            buffers: &[],
        },
        primitive: wgpu::PrimitiveState::default(),
        depth_stencil,
        multisample: wgpu::MultisampleState::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some(entry),
            compilation_options: wgpu::PipelineCompilationOptions {
                constants,
                ..Default::default()
            },
            targets: &[Some(wgpu::ColorTargetState {
                format,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// Where a full-screen lighting pass writes: the HDR target, which the tonemap pass
/// then reads, or, when nothing else reads HDR, the output itself through the shader's
/// `fs_display` entry point, which tonemaps as the tonemap pass does (one full-screen
/// pass fewer).
#[derive(Clone, Copy, Debug)]
pub enum ShadeTarget<'a> {
    Hdr,
    Display(&'a wgpu::TextureView, wgpu::TextureFormat),
}

impl<'a> ShadeTarget<'a> {
    /// The view to draw into.
    pub fn view(self, targets: &'a FrameTargets) -> &'a wgpu::TextureView {
        match self {
            ShadeTarget::Hdr => &targets.hdr().view,
            ShadeTarget::Display(view, _) => view,
        }
    }
}

/// A full-screen lighting shader's pipelines, built on first use per flag set,
/// [`ShadeTarget`] (the display format is the renderer's one output format) and
/// [`PixelTest`]; under `PixelTest::Sky` the shader's sky entry point.
#[derive(Debug, Default)]
pub(crate) struct ShadePipelines {
    hdr: [Variants<wgpu::RenderPipeline>; 4],
    display: [Variants<wgpu::RenderPipeline>; 4],
}

impl ShadePipelines {
    pub fn get(
        &mut self,
        device: &wgpu::Device,
        path: &'static str,
        flags: &'static [&'static str],
        layouts: &[&wgpu::BindGroupLayout],
        target: ShadeTarget<'_>,
        test: PixelTest,
    ) -> &wgpu::RenderPipeline {
        let variant = |f| ShaderVariant::new(path, f);
        let sky = test == PixelTest::Sky;
        let (set, format, entry, display) = match target {
            ShadeTarget::Hdr => (
                &mut self.hdr,
                HDR_FORMAT,
                if sky { "fs_sky" } else { "fs" },
                false,
            ),
            ShadeTarget::Display(_, format) => (
                &mut self.display,
                format,
                if sky { "fs_sky_display" } else { "fs_display" },
                true,
            ),
        };
        // Behind the geometry test the shader's sky branch is dead; the constant lets
        // the driver drop it (lavapipe ran its cube read for every pixel: 15 ms of a
        // 720p frame with an environment).
        let geometry_only = (
            "GEOMETRY_ONLY",
            f64::from(u8::from(test == PixelTest::Geometry)),
        );
        let constants = [geometry_only, encode_srgb_constant(format)];
        let constants = if display {
            &constants[..]
        } else {
            &constants[..1]
        };
        set[test as usize].get(flags, |f| {
            let (v, state) = (variant(f), test.state());
            fullscreen_pipeline_with(device, &v, layouts, format, entry, state, constants)
        })
    }

    /// Draws a full-screen lighting pass: with `split` (the shadow stencil was marked
    /// this frame), `flags` on the marked pixels and the same without SHADOWS on the
    /// others, each behind the early stencil test; otherwise the sky's colour where the
    /// G-buffer holds no geometry and `flags` where it does, each behind an early depth
    /// test, so that the shading code never runs for the sky.
    #[allow(clippy::too_many_arguments)]
    pub fn draw(
        &mut self,
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        label: &str,
        path: &'static str,
        flags: &'static [&'static str],
        layouts: &[&wgpu::BindGroupLayout],
        groups: [&wgpu::BindGroup; 2],
        targets: &FrameTargets,
        target: ShadeTarget<'_>,
        split: bool,
        timestamps: Option<wgpu::RenderPassTimestampWrites<'_>>,
    ) {
        let split = split && flags.contains(&"SHADOWS");
        let tests = if split {
            &targets.shadow_stencil().view
        } else {
            &targets.depth.view
        };
        let mut pass = begin_overwrite(
            encoder,
            label,
            target.view(targets),
            Some(tests),
            timestamps,
        );
        if !split {
            let sky = self.get(device, path, flags, layouts, target, PixelTest::Sky);
            draw_fullscreen_with(&mut pass, sky, groups, None);
            let lit = self.get(device, path, flags, layouts, target, PixelTest::Geometry);
            draw_fullscreen_with(&mut pass, lit, groups, None);
            return;
        }
        let shadowed = self.get(device, path, flags, layouts, target, PixelTest::Stencil);
        draw_fullscreen_with(&mut pass, shadowed, groups, Some(shadow_stencil::MARKED));
        let plain = self.get(
            device,
            path,
            without_shadows(flags),
            layouts,
            target,
            PixelTest::Stencil,
        );
        draw_fullscreen_with(&mut pass, plain, groups, Some(0));
    }
}

/// A render pass with one colour attachment that is overwritten, and `tested` (the
/// shadow stencil or the G-buffer's depth) as a read-only depth-stencil attachment.
pub(crate) fn begin_overwrite<'e>(
    encoder: &'e mut wgpu::CommandEncoder,
    label: &str,
    target: &wgpu::TextureView,
    tested: Option<&wgpu::TextureView>,
    timestamps: Option<wgpu::RenderPassTimestampWrites<'_>>,
) -> wgpu::RenderPass<'e> {
    let clear = wgpu::LoadOp::Clear(wgpu::Color::BLACK);
    let tested = tested.map(|view| (view, None));
    begin_color_pass(encoder, label, target, clear, tested, timestamps)
}

/// A render pass with one colour attachment loaded by `load`, and optionally a
/// stencil attachment with its operations (`None`: read-only).
pub(crate) fn begin_color_pass<'e>(
    encoder: &'e mut wgpu::CommandEncoder,
    label: &str,
    target: &wgpu::TextureView,
    load: wgpu::LoadOp<wgpu::Color>,
    stencil: Option<(&wgpu::TextureView, Option<wgpu::Operations<u32>>)>,
    timestamps: Option<wgpu::RenderPassTimestampWrites<'_>>,
) -> wgpu::RenderPass<'e> {
    encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view: target,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations {
                load,
                store: wgpu::StoreOp::Store,
            },
        })],
        depth_stencil_attachment: stencil.map(|(view, stencil_ops)| {
            wgpu::RenderPassDepthStencilAttachment {
                view,
                depth_ops: None,
                stencil_ops,
            }
        }),
        timestamp_writes: timestamps,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}

/// A full-screen triangle in `pass`, groups 0 and 1, with a stencil reference.
pub(crate) fn draw_fullscreen_with(
    pass: &mut wgpu::RenderPass<'_>,
    pipeline: &wgpu::RenderPipeline,
    groups: [&wgpu::BindGroup; 2],
    stencil_reference: Option<u32>,
) {
    pass.set_pipeline(pipeline);
    if let Some(r) = stencil_reference {
        pass.set_stencil_reference(r);
    }
    pass.set_bind_group(0, groups[0], &[]);
    pass.set_bind_group(1, groups[1], &[]);
    pass.draw(0..3, 0..1);
}

/// Draws a full-screen triangle with the view group at 0 and `group` at 1.
pub(crate) fn draw_fullscreen(
    encoder: &mut wgpu::CommandEncoder,
    label: &str,
    pipeline: &wgpu::RenderPipeline,
    view_group: &wgpu::BindGroup,
    group: &wgpu::BindGroup,
    target: &wgpu::TextureView,
    timestamps: Option<wgpu::RenderPassTimestampWrites<'_>>,
) {
    let mut pass = begin_overwrite(encoder, label, target, None, timestamps);
    draw_fullscreen_with(&mut pass, pipeline, [view_group, group], None);
}
