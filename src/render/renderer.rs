//! The frame: the passes a frame needs, compiled into a [`graph`](super::graph) from
//! what each declares it reads and writes — shadow maps → G-buffer → lighting (by the
//! chosen method) → tonemap, or a debug view — plus any a game added. Every pass is
//! reported in [`FrameStats`] as run or skipped, with the reason.

use super::context::{GpuContext, GpuFault};
use super::counters::LightCounters;
use super::gpu_types::ViewUniform;
use super::graph::pass::{FramePlan, Pass, PassContext, Stage};
use super::graph::pool::TextureKey;
use super::graph::{self, CompiledGraph, InsertPoint, Node, Resource, TexturePool};
use super::passes::clustered::{Grid, LightListPass};
use super::passes::{
    LightingFlags, auto_exposure::AutoExposurePass, debug_view::DebugViewPass,
    forward::ForwardPass, forward_lists::ForwardListsPass, gbuffer::GBufferPass,
    lighting::LightingPass, multipass::MultipassPass, shadows::ShadowPass, tonemap::TonemapPass,
    transparent::TransparentPass, uniform_entry, volumes::VolumesPass, with_lightmaps,
};
use super::scene_gpu::SceneGpu;
use super::stats::{ExposureStats, FrameStats, PassStats, ShadowAtlasStats};
use super::targets::{FrameTargets, Target, hdr_key};
use super::timing::{FrameTimes, GpuTimer};
use crate::frame::{AoMode, DebugView, Exposure, FrameData, LightType, LightingMethod};
use std::collections::VecDeque;
use std::time::Instant;

/// Why a frame was not rendered.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum RenderError {
    #[error("{width}×{height} exceeds the device's {limit} ({max}); render at most {max}×{max}")]
    TooLarge {
        width: u32,
        height: u32,
        limit: &'static str,
        max: u64,
    },
    #[error("the GPU ran out of memory rendering the frame: {0}")]
    OutOfMemory(String),
    #[error("the GPU rejected the frame: {0}")]
    Validation(String),
    #[error("shader: {0}")]
    Shader(#[from] super::shader_lib::ShaderError),
    #[error(
        "the GPU device was lost ({0}); a new GpuContext and renderer are needed (a driver \
         reset, or the device was destroyed)"
    )]
    DeviceLost(String),
}

impl RenderError {
    fn from_faults(faults: Vec<GpuFault>) -> Option<RenderError> {
        let oom = faults.iter().find(|f| f.out_of_memory);
        let first = oom.or(faults.first())?;
        let more = match faults.len() {
            1 => String::new(),
            n => format!(" (and {} more)", n - 1),
        };
        let msg = format!("{}{more}", first.message);
        Some(if first.out_of_memory {
            RenderError::OutOfMemory(msg)
        } else {
            RenderError::Validation(msg)
        })
    }
}

/// Which view of the renderer a frame is for: each has its own targets, view uniform
/// and timings, so views of different sizes and settings (a second camera, a probe
/// face, a picture-in-picture) do not disturb each other. [`Renderer::render`] is view 0.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ViewId(pub u32);

/// A view's own GPU state.
#[derive(Debug)]
struct ViewState {
    id: ViewId,
    targets: Option<FrameTargets>,
    buffer: wgpu::Buffer,
    /// The view uniform and the shadow resources, by the shadow pass's version.
    group: Option<((u64, u64, u64), wgpu::BindGroup)>,
    timer: GpuTimer,
    hdr_kept: bool,
    /// Auto exposure's buffers and adaptation, once the view auto-exposes.
    exposure: Option<super::passes::auto_exposure::ExposureState>,
    /// The newest GPU timings read back, and how many frames old they are.
    times: Option<FrameTimes>,
    /// Submissions still in flight, oldest first.
    in_flight: VecDeque<wgpu::SubmissionIndex>,
    /// Levels of detail and the depth of the view's last frame, for occlusion culling.
    geometry: super::geometry::ViewGeometry,
}

/// A pass's place in the frame: lamplight's own passes in stage order, a game's right
/// after the stage its [`InsertPoint`] names.
fn slot_key(stage: Stage, custom: bool) -> u32 {
    stage as u32 * 2 + custom as u32
}

/// Whether a [`slot_key`] is a game's pass.
fn is_custom(key: u32) -> bool {
    key % 2 == 1
}

/// Renders [`FrameData`] into a colour target of the format given at creation.
#[derive(Debug)]
pub struct Renderer {
    ctx: GpuContext,
    output_format: wgpu::TextureFormat,
    view_layout: wgpu::BindGroupLayout,
    shadows: ShadowPass,
    /// The view group binds the uniform shadow tables (group 0, 6–8): the device allows
    /// [`super::passes::UNIFORM_BUFFERS_WITH_SHADOW_TABLES`] uniform buffers per stage.
    /// Without them, or when [`Renderer::set_uniform_shadow_tables`] turned them off,
    /// shadows read the storage tables.
    shadow_tables_bound: bool,
    shadow_tables_on: bool,
    /// The environment map's prefiltered cube, SH and BRDF table (group 0, 16–19).
    environment: super::passes::environment::EnvironmentGpu,
    /// The reflection probes' cubes and table (group 0, 20–21).
    probes: super::passes::probes::ProbesGpu,
    /// Every other pass, in frame order, with its [`slot_key`].
    passes: Vec<(u32, Box<dyn Pass>)>,
    counters: LightCounters,
    /// Shared with the `nonfinite_count` pass.
    nonfinite_counter: super::passes::nonfinite_count::NonfiniteCounter,
    scene: SceneGpu,
    views: Vec<ViewState>,
    /// The view [`Self::targets`] and [`Self::hdr_kept`] describe.
    last_view: usize,
    pool: TexturePool,
    /// Write the HDR target every frame (see [`Renderer::set_keep_hdr`]).
    keep_hdr: bool,
    /// Frames recorded ahead of the GPU; 0 waits for each frame.
    frames_in_flight: usize,
    /// > 0 while a probe's faces are rendered.
    capture_depth: u32,
    graph: Option<CompiledGraph>,
}

/// The method `auto` picks, and why.
pub fn resolve_method(frame: &FrameData) -> (LightingMethod, String) {
    let requested = frame.view.settings.lighting;
    if requested != LightingMethod::Auto {
        return (requested, "requested".into());
    }
    let local = frame
        .lights
        .iter()
        .filter(|l| l.ty != LightType::Directional)
        .count();
    if local == 0 {
        (
            LightingMethod::DeferredNaive,
            format!(
                "auto: {} lights, none local: nothing to cull",
                frame.lights.len()
            ),
        )
    } else {
        (
            LightingMethod::DeferredClustered,
            format!(
                "auto: {local} local lights: clustered culling evaluates the fewest lights (BENCHMARKS.md)"
            ),
        )
    }
}

/// What [`FrameStats::shader_specialisations`] says about a frame's lighting flags.
fn shader_specialisations(
    lights: usize,
    light_ubo: bool,
    light_windows: bool,
    point_lights_only: bool,
) -> Vec<String> {
    let cap = super::passes::LIGHT_UBO_CAPACITY;
    let mut out = vec![if light_ubo {
        format!("LIGHT_UBO: {lights} lights fit the uniform light table ({cap}); shading reads it")
    } else if light_windows {
        format!(
            "LIGHT_WINDOWS: {lights} lights in {} uniform windows of {cap}; the light lists \
             are split by window and shading reads each window's binding",
            lights.div_ceil(cap)
        )
    } else {
        format!("storage lights: {lights} lights exceed the uniform light table ({cap})")
    }];
    if point_lights_only && lights > 0 {
        out.push(
            "POINT_LIGHTS_ONLY: no spot or directional light; their code is compiled out".into(),
        );
    }
    if lights == 0 {
        out.push("NO_LIGHTS: the frame has no lights; the light loops are compiled out".into());
    }
    out
}

/// The method that runs for a frame with lightmaps when `method` is a forward one: the
/// forward shaders do not read lightmaps, so the deferred method `auto` would pick.
pub fn lightmap_fallback(
    frame: &FrameData,
    method: LightingMethod,
) -> Option<(LightingMethod, String)> {
    if frame.lightmaps.is_none() || method.is_deferred() {
        return None;
    }
    let local = frame.lights.iter().any(|l| l.ty != LightType::Directional);
    let to = if local {
        LightingMethod::DeferredClustered
    } else {
        LightingMethod::DeferredNaive
    };
    Some((
        to,
        format!(
            "{} does not read lightmaps and the frame has them; {} shades instead",
            method.name(),
            to.name()
        ),
    ))
}

/// Methods this renderer implements; the others fall back to `deferred-naive`, saying so.
pub fn implemented(method: LightingMethod) -> bool {
    matches!(
        method,
        LightingMethod::ForwardNaive
            | LightingMethod::ForwardLists
            | LightingMethod::ForwardMultipass
            | LightingMethod::DeferredNaive
            | LightingMethod::DeferredVolumes
            | LightingMethod::DeferredTiled
            | LightingMethod::DeferredClustered
    )
}

impl Renderer {
    /// Builds the passes up front; shader variants compile on first use (or in
    /// [`Self::warm_up`]).
    pub fn new(ctx: &GpuContext, output_format: wgpu::TextureFormat) -> Renderer {
        let device = &ctx.device;
        let fragment = wgpu::ShaderStages::FRAGMENT;
        let env_entries = super::passes::environment::view_layout_entries();
        let probe_entries = super::passes::probes::view_layout_entries();
        let shadow_tables_bound = device.limits().max_uniform_buffers_per_shader_stage
            >= super::passes::UNIFORM_BUFFERS_WITH_SHADOW_TABLES;
        let table_entries: Vec<wgpu::BindGroupLayoutEntry> = (0
            ..super::passes::SHADOW_TABLE_WINDOWS as u32)
            .filter(|_| shadow_tables_bound)
            .map(|w| wgpu::BindGroupLayoutEntry {
                binding: 6 + w,
                visibility: fragment,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            })
            .collect();
        let view_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("view"),
            // The view, then the shadow maps the SHADOWS variants sample.
            entries: &[
                uniform_entry(0),
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: fragment,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Depth,
                        view_dimension: wgpu::TextureViewDimension::D2Array,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: fragment,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Comparison),
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 3,
                    visibility: fragment,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                super::passes::storage_entry(4, fragment),
                // Also read by the light-list culling, which flags the tiles that
                // shadow-mapped lights reach.
                super::passes::storage_entry(5, fragment | wgpu::ShaderStages::COMPUTE),
                // The environment (`ENVIRONMENT` variants): 16 uniform, 17 cube,
                // 18 sampler, 19 BRDF table.
                env_entries[0],
                env_entries[1],
                env_entries[2],
                env_entries[3],
                // The reflection probes (`PROBES` variants): 20 table, 21 cube array.
                probe_entries[0],
                probe_entries[1],
            ]
            .into_iter()
            // The uniform shadow tables (`SHADOW_UBO` variants): 6, 7, 8.
            .chain(table_entries)
            .collect::<Vec<_>>(),
        });
        let shadows = ShadowPass::new(device);
        let mut scene = SceneGpu::new(device, &ctx.queue);
        if ctx.is_cpu() {
            scene.samplers.anisotropy = super::textures::ANISOTROPY_CPU;
        }
        let blend = ctx.float32_blendable;
        let vl = &view_layout;
        let nonfinite = super::passes::nonfinite_count::NonfiniteCountPass::new(device);
        let nonfinite_counter = nonfinite.counter.clone();
        // Lamplight's own passes, in frame order: one line each.
        let builtin: Vec<(Stage, Box<dyn Pass>)> = vec![
            (Stage::Lighting, Box::new(GBufferPass::new(device, vl))),
            (
                Stage::Lighting,
                Box::new(super::passes::ssao::SsaoPass::new(device, vl)),
            ),
            (Stage::Lighting, Box::new(ForwardPass::new(device, vl))),
            (Stage::Lighting, Box::new(ForwardListsPass::new(device, vl))),
            (
                Stage::Lighting,
                Box::new(MultipassPass::new(device, vl, blend)),
            ),
            (Stage::Lighting, Box::new(LightingPass::new(device, vl))),
            (
                Stage::Lighting,
                Box::new(VolumesPass::new(device, vl, blend)),
            ),
            (
                Stage::Lighting,
                Box::new(LightListPass::new(device, vl, Grid::Tiles)),
            ),
            (
                Stage::Lighting,
                Box::new(LightListPass::new(device, vl, Grid::Clusters)),
            ),
            (Stage::Lighting, Box::new(TransparentPass::new(device, vl))),
            (Stage::Tonemap, Box::new(nonfinite)),
            (Stage::Tonemap, Box::new(AutoExposurePass::new(device))),
            (
                Stage::Tonemap,
                Box::new(TonemapPass::new(device, vl, output_format)),
            ),
            (
                Stage::Tonemap,
                Box::new(super::passes::antialias::AntiAliasPass::new(
                    device,
                    output_format,
                )),
            ),
            (
                Stage::Display,
                Box::new(DebugViewPass::new(device, vl, output_format)),
            ),
        ];
        Renderer {
            passes: builtin
                .into_iter()
                .map(|(stage, p)| (slot_key(stage, false), p))
                .collect(),
            counters: LightCounters::new(device),
            nonfinite_counter,
            scene,
            views: Vec::new(),
            last_view: 0,
            pool: TexturePool::default(),
            keep_hdr: false,
            frames_in_flight: 0,
            capture_depth: 0,
            graph: None,
            view_layout,
            shadows,
            shadow_tables_bound,
            shadow_tables_on: true,
            environment: super::passes::environment::EnvironmentGpu::new(device, &ctx.queue),
            probes: super::passes::probes::ProbesGpu::new(device),
            output_format,
            ctx: ctx.clone(),
        }
    }

    /// Adds a game's own pass at `at`. Its [`Pass::declare`] says what it reads and
    /// writes each frame: a pass at [`InsertPoint::AfterLighting`] that reads and writes
    /// [`Resource::HDR`] gets the lit image and a second HDR texture to write; one at
    /// [`InsertPoint::AfterTonemap`] or [`InsertPoint::End`] that reads and writes
    /// [`Resource::DISPLAY`] gets the display image so far and the output to write.
    /// Passes at the same point run in the order they were added.
    pub fn add_pass(&mut self, at: InsertPoint, pass: Box<dyn Pass>) {
        let stage = match at {
            InsertPoint::AfterLighting => Stage::Lighting,
            InsertPoint::AfterTonemap => Stage::Tonemap,
            InsertPoint::End => Stage::Display,
        };
        let key = slot_key(stage, true);
        let i = self.passes.partition_point(|(k, _)| *k <= key);
        self.passes.insert(i, (key, pass));
    }

    /// Up to `n` frames recorded before the GPU finishes the oldest (0: every frame
    /// waits for the GPU, so its stats carry its own timings). With `n > 0` the pass
    /// timings in a frame's stats are those of an earlier frame
    /// ([`FrameStats::timings_frames_late`]).
    pub fn set_frames_in_flight(&mut self, n: usize) {
        self.frames_in_flight = n;
    }

    pub fn frames_in_flight(&self) -> usize {
        self.frames_in_flight
    }

    /// Whether shadowed frames may read the shadow tables from uniform windows
    /// (`SHADOW_UBO`, on by default where the device allows it); off, they read the
    /// storage tables. For comparing the two paths.
    pub fn set_uniform_shadow_tables(&mut self, on: bool) {
        self.shadow_tables_on = on;
    }

    #[allow(clippy::too_many_arguments)]
    fn view_group(
        device: &wgpu::Device,
        layout: &wgpu::BindGroupLayout,
        view_buffer: &wgpu::Buffer,
        shadows: &ShadowPass,
        scene: &SceneGpu,
        environment: &super::passes::environment::EnvironmentGpu,
        probes: &super::passes::probes::ProbesGpu,
        shadow_tables: bool,
    ) -> wgpu::BindGroup {
        let [e16, e17, e18, e19] = environment.bindings();
        let [p20, p21] = probes.bindings();
        let window = (super::passes::SHADOW_WINDOW_ROWS * 16) as u64;
        let tables = (0..super::passes::SHADOW_TABLE_WINDOWS as u32)
            .filter(|_| shadow_tables)
            .map(|w| wgpu::BindGroupEntry {
                binding: 6 + w,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &shadows.table,
                    offset: w as u64 * window,
                    size: wgpu::BufferSize::new(window),
                }),
            });
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("view"),
            layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: view_buffer.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(shadows.atlas_view()),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::Sampler(&shadows.linear),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    // The first window only (a uniform binding's guaranteed size).
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer: &scene.light_ubo,
                        offset: 0,
                        size: wgpu::BufferSize::new(
                            (super::passes::LIGHT_UBO_CAPACITY * super::scene_gpu::LIGHT_UBO_STRIDE)
                                as u64,
                        ),
                    }),
                },
                wgpu::BindGroupEntry {
                    binding: 4,
                    resource: shadows.maps.buffer.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 5,
                    resource: shadows.light_shadows.buffer.as_entire_binding(),
                },
                e16,
                e17,
                e18,
                e19,
                p20,
                p21,
            ]
            .into_iter()
            .chain(tables)
            .collect::<Vec<_>>(),
        })
    }

    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    pub fn output_format(&self) -> wgpu::TextureFormat {
        self.output_format
    }

    /// The G-buffer and HDR target of the last rendered view.
    pub fn targets(&self) -> Option<&FrameTargets> {
        self.views.get(self.last_view)?.targets.as_ref()
    }

    /// The targets of `view`.
    pub fn view_targets(&self, view: ViewId) -> Option<&FrameTargets> {
        self.views.iter().find(|v| v.id == view)?.targets.as_ref()
    }

    /// The last frame's compiled graph ([`CompiledGraph::to_dot`] draws it).
    pub fn graph(&self) -> Option<&CompiledGraph> {
        self.graph.as_ref()
    }

    /// Keep the lit radiance in the HDR target for reading back. Off by default: then
    /// the full-screen deferred methods tonemap in their lighting shader and write the
    /// output directly, and the tonemap pass is skipped.
    pub fn set_keep_hdr(&mut self, keep: bool) {
        self.keep_hdr = keep;
    }

    /// Whether the last frame's radiance is in the HDR target (lit views only).
    pub fn hdr_kept(&self) -> bool {
        self.views.get(self.last_view).is_some_and(|v| v.hdr_kept)
    }

    /// Textures the renderer's pool has created so far (reuse keeps this flat).
    pub fn textures_created(&self) -> u64 {
        self.pool.created()
    }

    /// GPU memory of every view's targets, and of textures the pool holds for reuse.
    pub fn target_bytes(&self) -> (u64, u64) {
        let views = self
            .views
            .iter()
            .filter_map(|v| v.targets.as_ref())
            .map(FrameTargets::bytes)
            .sum();
        (views, self.pool.free_bytes())
    }

    /// Compiles the pipelines `frame` needs by rendering it once into a scratch
    /// output, so that the first shown frame does not stall on shader compilation.
    /// Returns the warm-up frame's stats.
    pub fn warm_up(&mut self, frame: &FrameData) -> Result<FrameStats, RenderError> {
        let (w, h) = (frame.view.width.max(1), frame.view.height.max(1));
        let key = TextureKey {
            format: self.output_format,
            width: w,
            height: h,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
        };
        self.check_size(w, h)?;
        let scratch = self.pool.acquire(&self.ctx.device, "warm-up output", key);
        let stats = self.render(frame, &scratch.view);
        self.pool.release(scratch);
        stats
    }

    /// Refuses sizes over the device's texture limit.
    fn check_size(&self, w: u32, h: u32) -> Result<(), RenderError> {
        let max = self.ctx.device.limits().max_texture_dimension_2d;
        if w > max || h > max {
            return Err(RenderError::TooLarge {
                width: w,
                height: h,
                limit: "max_texture_dimension_2d",
                max: max as u64,
            });
        }
        Ok(())
    }

    /// Renders one frame of view 0 into `output`.
    pub fn render(
        &mut self,
        frame: &FrameData,
        output: &wgpu::TextureView,
    ) -> Result<FrameStats, RenderError> {
        self.render_view(ViewId(0), frame, output)
    }

    /// Renders several views in the order given, each into its own output.
    pub fn render_views(
        &mut self,
        views: &[(ViewId, &FrameData, &wgpu::TextureView)],
    ) -> Vec<Result<FrameStats, RenderError>> {
        views
            .iter()
            .map(|(id, frame, output)| self.render_view(*id, frame, output))
            .collect()
    }

    fn view_index(&mut self, id: ViewId) -> usize {
        if let Some(i) = self.views.iter().position(|v| v.id == id) {
            return i;
        }
        let buffer = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("view"),
            size: size_of::<ViewUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.views.push(ViewState {
            id,
            targets: None,
            buffer,
            group: None,
            timer: GpuTimer::new(&self.ctx),
            hdr_kept: false,
            exposure: None,
            times: None,
            in_flight: VecDeque::new(),
            geometry: Default::default(),
        });
        self.views.len() - 1
    }

    /// The method that runs, and why: the requested one, or what stands in for it.
    fn choose_method(&self, frame: &FrameData) -> (LightingMethod, String) {
        let (mut method, mut reason) = resolve_method(frame);
        if !implemented(method) {
            reason = format!(
                "{} is not implemented yet; deferred-naive shades instead",
                method.name()
            );
            method = LightingMethod::DeferredNaive;
        }
        if let Some((m, r)) = lightmap_fallback(frame, method) {
            method = m;
            reason = r;
        }
        // lavapipe ends a shader invocation's loops after 65,535 iterations in all, and
        // the cluster assignment walks a light's tiles (and their slices) in one
        // invocation: past that many clusters a screen-filling light would be cut short.
        let clusters = Grid::Clusters.lists(frame.view.width, frame.view.height).0;
        if method == LightingMethod::DeferredClustered
            && self.ctx.is_cpu()
            && clusters > super::passes::clustered::CPU_LOOP_LIMIT
        {
            reason = format!(
                "{clusters} clusters at {}×{} exceed what one invocation of the cluster \
                 assignment may loop over on a CPU adapter (65,535 iterations); \
                 deferred-tiled shades instead",
                frame.view.width, frame.view.height
            );
            method = LightingMethod::DeferredTiled;
        }
        let grid = match method {
            LightingMethod::DeferredTiled => Some(Grid::Tiles),
            LightingMethod::DeferredClustered => Some(Grid::Clusters),
            _ => None,
        };
        if let Some(grid) = grid {
            // The pool's starting size (it grows with demand, up to the limit).
            let (lists, per_list) = grid.lists(frame.view.width, frame.view.height);
            let bytes = lists as u64 * per_list as u64 * 2;
            let limits = self.ctx.device.limits();
            let max = (limits.max_storage_buffer_binding_size as u64).min(limits.max_buffer_size);
            if bytes > max {
                reason = format!(
                    "{}'s light lists at {}×{} need {} MiB, over the device's storage \
                     buffer limit ({} MiB); deferred-naive shades instead",
                    method.name(),
                    frame.view.width,
                    frame.view.height,
                    bytes >> 20,
                    max >> 20
                );
                method = LightingMethod::DeferredNaive;
            }
        }
        (method, reason)
    }

    /// Validates the frame's probes, captures those whose policy says so
    /// ([`crate::probes::capture_decision`]) and writes the probe table.
    fn update_probes(
        &mut self,
        frame: &FrameData,
        lit_final: bool,
    ) -> Result<super::passes::probes::ProbeFrameStats, RenderError> {
        use crate::probes::{CAPTURE_SIZE, CaptureRecord, MAX_PROBES, capture_decision};
        let mut stats = super::passes::probes::ProbeFrameStats {
            capture_size: CAPTURE_SIZE,
            mips: super::passes::probes::PROBE_MIPS,
            ..Default::default()
        };
        if frame.probes.is_empty() {
            stats.reason = Some(
                "the frame has no reflection probes: nothing is captured and no probe code \
                 is built (no PROBES flag)"
                    .into(),
            );
            return Ok(stats);
        }
        if !lit_final {
            stats.reason = Some(format!(
                "debug view `{}` shows no probe light",
                frame.view.settings.debug_view.name()
            ));
            return Ok(stats);
        }
        let mut valid = Vec::new();
        for p in frame.probes.iter() {
            match p.validate() {
                Ok(()) if valid.len() < MAX_PROBES => valid.push(p),
                Ok(()) => stats.rejected.push(format!(
                    "reflection probe `{}`: over the {MAX_PROBES} probes a frame shades",
                    p.name
                )),
                Err(e) => stats.rejected.push(e.to_string()),
            }
        }
        if valid.is_empty() {
            stats.reason = Some(
                "every reflection probe was rejected (see rejected); no probe code is built".into(),
            );
            return Ok(stats);
        }
        let device = self.ctx.device.clone();
        self.probes.ensure_textures(&device);
        self.probes.frame += 1;
        let clock = self.probes.frame;
        let compensation = frame.environment.as_ref().is_none_or(|e| e.compensation);
        // The table first: the face views of a capture are shaded with it.
        self.probes
            .write_table(&self.ctx.queue, &valid, compensation);
        for (slot, p) in valid.iter().enumerate() {
            let (baked, why_not) = baked_cube(frame, p);
            if let Some(b) = baked {
                let generation = frame.lightmaps.as_ref().map_or(0, |l| l.generation);
                // A capture taken before the lightmaps came is not kept: without them
                // again, the probe captures anew.
                self.probes.records.remove(&p.name);
                let mut entry = super::passes::probes::ProbeStats {
                    name: p.name.clone(),
                    shape: p.proxy.name(),
                    parallax: p.parallax,
                    update: p.update.name(),
                    slot: slot as u32,
                    captured: false,
                    baked: true,
                    ..Default::default()
                };
                match self.probes.baked.get(&p.name) {
                    Some(&(g, s, at)) if g == generation && s == slot => {
                        entry.reason = format!(
                            "baked: its cube {} from the lightmaps' bake, prefiltered at frame {at} (not captured)",
                            b.file
                        );
                        entry.captured_at_frame = at;
                    }
                    _ => {
                        let start = Instant::now();
                        let ctx = self.ctx.clone();
                        self.probes.upload_baked(&ctx.queue, &b.texels);
                        self.probes.prefilter(
                            &ctx.device,
                            &ctx.queue,
                            self.environment.sampler(),
                            slot,
                        );
                        ctx.wait_idle();
                        if let Some(e) = RenderError::from_faults(ctx.errors.take()) {
                            return Err(e);
                        }
                        entry.prefilter_ms = Some(start.elapsed().as_secs_f64() * 1e3);
                        entry.reason = format!(
                            "baked: its cube {} from the lightmaps' bake, uploaded and prefiltered (not captured)",
                            b.file
                        );
                        entry.captured_at_frame = clock;
                        self.probes
                            .baked
                            .insert(p.name.clone(), (generation, slot, clock));
                    }
                }
                stats.probes.push(entry);
                continue;
            }
            self.probes.baked.remove(&p.name);
            let signature = p.content_signature(frame);
            let last = self
                .probes
                .records
                .get(&p.name)
                .filter(|(_, s)| *s == slot)
                .map(|(r, _)| r);
            let (capture, mut reason) = capture_decision(p, last, signature, clock);
            if let Some(w) = why_not {
                reason = format!("{reason}; {w}");
            }
            let mut entry = super::passes::probes::ProbeStats {
                name: p.name.clone(),
                shape: p.proxy.name(),
                parallax: p.parallax,
                update: p.update.name(),
                slot: slot as u32,
                captured: capture,
                reason,
                captured_at_frame: last.map_or(clock, |r| r.frame),
                ..Default::default()
            };
            if capture {
                let (wall, faces, prefilter) = self.capture_probe(frame, p, slot)?;
                entry.capture_ms = Some(wall);
                entry.faces_gpu_ms = faces;
                entry.prefilter_ms = Some(prefilter);
                entry.captured_at_frame = clock;
                self.probes.records.insert(
                    p.name.clone(),
                    (
                        CaptureRecord {
                            signature,
                            request: p.request,
                            frame: clock,
                        },
                        slot,
                    ),
                );
            }
            stats.probes.push(entry);
        }
        stats.enabled = true;
        stats.covered_by = valid
            .iter()
            .find(|p| {
                frame
                    .visible
                    .iter()
                    .all(|&i| p.covers(&frame.instances[i as usize].bounds))
            })
            .map(|p| p.name.clone());
        Ok(stats)
    }

    /// Renders the six faces of `probe` through the frame graph and prefilters them into
    /// `slot`. Returns the wall-clock capture time (GPU waited for), the face frames'
    /// summed GPU pass times (when timestamps are supported) and the copy + mips +
    /// prefilter time, in ms.
    fn capture_probe(
        &mut self,
        frame: &FrameData,
        probe: &crate::probes::ReflectionProbe,
        slot: usize,
    ) -> Result<(f64, Option<f64>, f64), RenderError> {
        use crate::probes::CAPTURE_SIZE;
        use glam::{Mat4, Vec3};
        let start = Instant::now();
        let size = CAPTURE_SIZE;
        // Looking along each cube face's axis, the up vectors that make the (mirrored)
        // image the face as WGSL samples it (`environment/probe_capture.wgsl`).
        const FACES: [(Vec3, Vec3); 6] = [
            (Vec3::X, Vec3::Y),
            (Vec3::NEG_X, Vec3::Y),
            (Vec3::Y, Vec3::NEG_Z),
            (Vec3::NEG_Y, Vec3::Z),
            (Vec3::Z, Vec3::Y),
            (Vec3::NEG_Z, Vec3::Y),
        ];
        let mut settings = frame.view.settings;
        settings.exposure = Exposure::Manual(1.0);
        settings.count_light_evaluations = false;
        settings.count_nonfinite = false;
        settings.debug_view = DebugView::Final;
        settings.anti_aliasing = crate::frame::AntiAliasing::Off;
        // Screen-space AO of a 90° face would darken each face's edges differently.
        settings.ambient_occlusion.mode = crate::frame::AoMode::Off;
        // The sky visibility needs the G-buffer's depth: a deferred method.
        if !settings.lighting.is_deferred() && settings.lighting != LightingMethod::Auto {
            settings.lighting = LightingMethod::Auto;
        }
        let (keep, in_flight) = (self.keep_hdr, self.frames_in_flight);
        self.keep_hdr = true;
        self.frames_in_flight = 0;
        let key = TextureKey {
            format: self.output_format,
            width: size,
            height: size,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
        };
        let ctx = self.ctx.clone();
        let scratch = self.pool.acquire(&ctx.device, "probe face output", key);
        let mut gpu_ms: Option<f64> = None;
        let mut result = Ok(());
        self.capture_depth += 1;
        for (face, (forward, up)) in FACES.iter().enumerate() {
            let world_from_view = Mat4::look_to_rh(probe.position, *forward, *up).inverse();
            let view = crate::frame::ViewData::new(
                world_from_view,
                std::f32::consts::FRAC_PI_2,
                0.02,
                size,
                size,
                settings,
            );
            let frustum = view.frustum();
            let visible: Vec<u32> = (0..frame.instances.len() as u32)
                .filter(|&i| frustum.intersects_aabb(&frame.instances[i as usize].bounds))
                .collect();
            let face_frame = FrameData {
                view,
                visible: std::sync::Arc::new(visible),
                probes: std::sync::Arc::new(Vec::new()),
                ..frame.clone()
            };
            let id = ViewId(PROBE_FACE_VIEW + face as u32);
            match self.render_one(id, &face_frame, &scratch.view, false) {
                Ok(st) => {
                    let ms: Vec<f64> = st.passes.iter().filter_map(|p| p.ms).collect();
                    if !ms.is_empty() {
                        *gpu_ms.get_or_insert(0.0) += ms.iter().sum::<f64>();
                    }
                }
                Err(e) => {
                    result = Err(e);
                    break;
                }
            }
            let Some(targets) = self
                .views
                .iter()
                .find(|v| v.id == id)
                .and_then(|v| v.targets.as_ref())
            else {
                continue;
            };
            let Some(hdr) = targets.hdr_if_any() else {
                continue;
            };
            self.probes.copy_face(
                &ctx.device,
                &ctx.queue,
                &hdr.view,
                &targets.depth.view,
                face as u32,
            );
        }
        self.capture_depth -= 1;
        self.pool.release(scratch);
        self.keep_hdr = keep;
        self.frames_in_flight = in_flight;
        result?;
        let prefilter_start = Instant::now();
        self.probes
            .prefilter(&ctx.device, &ctx.queue, self.environment.sampler(), slot);
        ctx.wait_idle();
        let prefilter_ms = prefilter_start.elapsed().as_secs_f64() * 1e3;
        if let Some(e) = RenderError::from_faults(ctx.errors.take()) {
            return Err(e);
        }
        Ok((start.elapsed().as_secs_f64() * 1e3, gpu_ms, prefilter_ms))
    }

    /// Renders one frame of `view` into `output`. With [`Self::set_frames_in_flight`]
    /// at 0 (the default) it waits for the GPU to finish the frame.
    pub fn render_view(
        &mut self,
        view: ViewId,
        frame: &FrameData,
        output: &wgpu::TextureView,
    ) -> Result<FrameStats, RenderError> {
        self.render_one(view, frame, output, true)
    }

    /// Whether [`Renderer::render_view`] is rendering a probe's face view.
    fn capturing(&self) -> bool {
        self.capture_depth > 0
    }

    /// Renders one frame of `view`; with `with_probes` its reflection probes are
    /// captured as their policy says and shaded with. A capture's own face views
    /// (`with_probes` false) are shaded with the probes as last captured (zero before
    /// their first capture: no sky seen, no reflections), which carries light between
    /// probes and over successive captures.
    fn render_one(
        &mut self,
        view: ViewId,
        frame: &FrameData,
        output: &wgpu::TextureView,
        with_probes: bool,
    ) -> Result<FrameStats, RenderError> {
        let start = Instant::now();
        let (sanitized, ignored_entities) = super::sanitize::sanitize_frame(frame);
        let frame = &sanitized;
        let (w, h) = (frame.view.width, frame.view.height);
        if let Some(why) = self.ctx.errors.lost() {
            return Err(RenderError::DeviceLost(why));
        }
        self.check_size(w, h)?;
        let lit_final = frame.view.settings.debug_view == DebugView::Final;
        let probe_stats = if !with_probes {
            super::passes::probes::ProbeFrameStats {
                enabled: self.capturing() && lit_final,
                capture_size: crate::probes::CAPTURE_SIZE,
                mips: super::passes::probes::PROBE_MIPS,
                reason: Some(
                    "a probe capture's face view: shaded with the probes as last captured".into(),
                ),
                ..Default::default()
            }
        } else if w == 0 || h == 0 {
            super::passes::probes::ProbeFrameStats {
                reason: Some("zero-sized output (minimised window)".into()),
                ..Default::default()
            }
        } else {
            self.update_probes(frame, lit_final)?
        };
        // Whatever was reported before this frame is someone else's.
        // (Shader errors stay: a pass may have built its pipelines at creation.)
        self.ctx.errors.take();
        let (method, method_reason) = self.choose_method(frame);
        let has_lightmaps = frame.lightmaps.is_some();
        let has_emission = frame_has_emission(frame);
        let mut stats = FrameStats {
            width: w,
            height: h,
            gbuffer_bytes_per_pixel: if has_lightmaps {
                super::gbuffer::BYTES_PER_PIXEL_LIGHTMAPS
            } else {
                super::gbuffer::BYTES_PER_PIXEL
            } + if has_emission {
                super::gbuffer::EMISSION_FORMAT
                    .block_copy_size(None)
                    .unwrap_or(8)
            } else {
                0
            },
            lights: frame.lights.len() as u32,
            method: method.name(),
            method_reason,
            ignored_entities,
            probes: probe_stats,
            ..Default::default()
        };
        let settings = &frame.view.settings;
        let debug = settings.debug_view;
        let lit = matches!(debug, DebugView::Final | DebugView::LightHeatmap);
        let shadow_plan = self.shadows.plan(frame);
        let shadows_sampled = lit && shadow_plan.any_requested && shadow_plan.samples();
        let light_ubo = frame.lights.len() <= super::passes::LIGHT_UBO_CAPACITY;
        let light_windows = !light_ubo
            && frame.lights.len()
                <= super::passes::LIGHT_WINDOWS_MAX * super::passes::LIGHT_UBO_CAPACITY
            && matches!(
                method,
                LightingMethod::DeferredTiled | LightingMethod::DeferredClustered
            );
        let point_lights_only = frame.lights.iter().all(|l| l.ty == LightType::Point);
        // The shadow tables as uniform windows where they fit (with the uniform light
        // table only: the light-list windows take the uniform bindings otherwise).
        let shadow_table =
            (shadows_sampled && light_ubo && self.shadow_tables_bound && self.shadow_tables_on)
                .then(|| shadow_plan.uniform_layout())
                .flatten();
        let environment_lit = frame.environment.is_some() && debug == DebugView::Final;
        let mut flags = LightingFlags::default()
            .with(LightingFlags::COUNT, settings.count_light_evaluations)
            .with(LightingFlags::HEATMAP, debug == DebugView::LightHeatmap)
            .with(LightingFlags::SHADOWS, shadows_sampled)
            .with(LightingFlags::LIGHT_UBO, light_ubo)
            .with(LightingFlags::LIGHT_WINDOWS, light_windows)
            .with(LightingFlags::POINT_LIGHTS_ONLY, point_lights_only)
            .with(LightingFlags::NO_LIGHTS, frame.lights.is_empty())
            .with(LightingFlags::ENVIRONMENT, environment_lit)
            .with(LightingFlags::PROBES, stats.probes.enabled)
            .with(
                LightingFlags::PROBE_LOOP,
                // The table's count: a capture's face views are shaded with it too.
                stats.probes.enabled && self.probes.table_count() > 1,
            )
            .with(
                LightingFlags::PROBES_COVER,
                stats.probes.covered_by.is_some() && environment_lit,
            )
            .with(LightingFlags::SHADOW_UBO, shadow_table.is_some())
            .with(
                LightingFlags::SHADOW_WINDOWS,
                shadow_table.is_some_and(|t| t.windows > 1),
            )
            .names();
        if has_lightmaps && method.is_deferred() {
            flags = with_lightmaps(flags);
        }
        let mut plan = FramePlan {
            frame,
            method,
            lit,
            shadows: &shadow_plan,
            flags,
            split: false,
            fused: false,
            resolves: self.ctx.float32_blendable,
            cpu_adapter: self.ctx.is_cpu(),
        };
        plan.split = plan.stencil_skip().is_none();
        // A game's passes declare first: the lighting tonemaps into the output itself
        // only when none of them reads HDR (lamplight's own declarations depend on it).
        let mut custom: Vec<Option<graph::PassDecl>> = self
            .passes
            .iter()
            .map(|(k, p)| is_custom(*k).then(|| p.declare(&plan)))
            .collect();
        let custom_reads_hdr = custom
            .iter()
            .flatten()
            .any(|d| d.skip.is_none() && d.reads.contains(&Resource::HDR));
        // Auto exposure meters the HDR image before the tonemap pass exposes it; blended
        // surfaces are drawn onto it after the lighting.
        plan.fused = !self.keep_hdr
            && !custom_reads_hdr
            && !super::passes::transparent::frame_has_transparent(frame)
            && !settings.count_nonfinite
            && !settings.exposure.is_auto()
            && debug == DebugView::Final
            && matches!(
                method,
                LightingMethod::DeferredNaive
                    | LightingMethod::DeferredTiled
                    | LightingMethod::DeferredClustered
            );
        let mut nodes = vec![Node {
            name: self.shadows.name(),
            decl: self.shadows.declare(&plan),
            custom: false,
        }];
        nodes.extend(self.passes.iter().zip(&mut custom).map(|((k, p), d)| Node {
            name: p.name(),
            decl: d.take().unwrap_or_else(|| p.declare(&plan)),
            custom: is_custom(*k),
        }));
        let g = graph::compile(nodes, &[Resource::DISPLAY, Resource::NONFINITE_COUNT]);
        let vi = self.view_index(view);
        self.last_view = vi;
        self.views[vi].hdr_kept = w > 0
            && h > 0
            && g.order
                .iter()
                .any(|&i| g.nodes[i].decl.writes.contains(&Resource::HDR));
        if w == 0 || h == 0 {
            stats.passes = pass_stats(&g, &[], Some("zero-sized output (minimised window)"));
            self.graph = Some(g);
            return Ok(stats);
        }
        stats.shader_specialisations = shader_specialisations(
            frame.lights.len(),
            light_ubo,
            light_windows,
            point_lights_only,
        );
        if flags.contains(&"SHADOWS") {
            stats.shader_specialisations.push(if plan.split {
                "SHADOWS on shadow-stencil tiles only: tiles whose light lists hold no \
                 shadow-mapped light run the variant without shadow code"
                    .into()
            } else {
                "SHADOWS on every pixel (see the shadow_stencil pass)".into()
            });
            let (lights, maps) = (shadow_plan.light_shadows.len(), shadow_plan.maps.len());
            stats.shader_specialisations.push(match shadow_table {
                Some(t) => format!(
                    "SHADOW_UBO: {lights} lights' and {maps} maps' shadow entries in {} \
                     uniform windows of 64 KiB; shading reads them there",
                    t.windows
                ),
                None => format!(
                    "storage shadow tables: {}",
                    if !self.shadow_tables_bound {
                        "the device binds too few uniform buffers per stage".to_string()
                    } else if !self.shadow_tables_on {
                        "uniform shadow tables turned off".to_string()
                    } else if !light_ubo {
                        format!("{lights} lights exceed the uniform light table")
                    } else {
                        format!(
                            "{lights} lights' and {maps} maps' entries exceed the uniform windows"
                        )
                    }
                ),
            });
        }

        let device = &self.ctx.device;
        let queue = &self.ctx.queue;
        let lit_environment = frame
            .environment
            .as_deref()
            .filter(|_| flags.contains(&"ENVIRONMENT"));
        stats.environment = self.environment.prepare(device, queue, lit_environment);
        if frame.environment.is_some() && lit_environment.is_none() {
            stats.environment.reason = Some(format!(
                "debug view `{}` shows no environment light",
                debug.name()
            ));
        }
        if lit_environment.is_some() {
            stats
                .shader_specialisations
                .push("ENVIRONMENT: image-based light and sky from the environment map".into());
        }
        stats
            .shader_specialisations
            .push(if flags.contains(&"PROBES") {
                match self.probes.table_count() {
                    1 => "PROBES: image-based light from one reflection probe, its code \
                          unrolled (no PROBE_LOOP)"
                        .to_string(),
                    n => {
                        format!("PROBES, PROBE_LOOP: image-based light from {n} reflection probes")
                    }
                }
            } else {
                format!(
                    "no PROBES: {}; the probe code is compiled out",
                    stats.probes.reason.as_deref().unwrap_or("no probes")
                )
            });
        if flags.contains(&"PROBES_COVER") {
            stats.shader_specialisations.push(format!(
                "PROBES_COVER: probe `{}` has full weight on every visible instance; the \
                 environment's specular fallback is compiled out",
                stats.probes.covered_by.as_deref().unwrap_or_default()
            ));
        }
        let state = &mut self.views[vi];
        if state
            .targets
            .as_ref()
            .is_none_or(|t| (t.width, t.height) != (w, h))
        {
            if let Some(old) = state.targets.take() {
                old.release(&mut self.pool);
            }
            state.targets = Some(FrameTargets::new(&mut self.pool, device, w, h));
        }
        if let (true, Exposure::Auto(a)) = (g.runs("auto_exposure"), settings.exposure) {
            let ex = state
                .exposure
                .get_or_insert_with(|| super::passes::auto_exposure::ExposureState::new(device));
            ex.begin(device, queue, &a, (w, h));
            ex.pending = true;
        } else if let Some(ex) = &mut state.exposure {
            // A frame without auto exposure: the next auto frame meters afresh.
            ex.reset();
        }
        let targets = state.targets.as_mut().expect("created above");
        targets.set_baked(device, has_lightmaps);
        targets.set_emission(device, has_emission);
        let has_ao = g.runs("ssao");
        targets.set_ao(device, has_ao);
        let ao = &settings.ambient_occlusion;
        let (slices, steps) = ao.quality.slices_steps();
        stats.ambient_occlusion = super::stats::AoStats {
            mode: if has_ao { AoMode::Ssao.name() } else { "off" },
            preset: ao.quality.name(),
            slices,
            steps,
            resolution: "half",
            radius: ao.radius,
            accumulated_frames: 0,
        };
        let uses = |r: Resource| {
            g.order.iter().any(|&i| {
                let d = &g.nodes[i].decl;
                d.writes.contains(&r) || d.reads.contains(&r)
            })
        };
        targets.provide(
            &mut self.pool,
            device,
            uses(Resource::HDR),
            plan.split
                && g.order.iter().any(|&i| {
                    g.nodes[i]
                        .decl
                        .subpasses
                        .iter()
                        .any(|(n, skip)| *n == "shadow_stencil" && skip.is_none())
                }),
        );
        let uploaded_ms = self.scene.texture_upload_ms;
        stats.upload_bytes = self.scene.sync(device, queue, frame);
        stats.texture_upload_ms = self.scene.texture_upload_ms - uploaded_ms;
        stats.texture_bytes = self.scene.texture_bytes;
        stats.material_warnings = self.scene.material_warnings();
        stats.lightmapped_instances = self.scene.lightmapped_instances();
        stats.lightmaps_ignored = self.scene.lightmaps_ignored.clone();
        stats.geometry =
            state
                .geometry
                .select(device, queue, frame, &mut self.scene, g.runs("gbuffer"));
        let mut uniform = ViewUniform::new(
            &frame.view,
            self.scene.light_count,
            self.scene.material_count,
            frame.visible_depth_range(),
        );
        uniform.flags[0] = has_emission as u32
            | (frame.view.settings.exact_surface as u32) << 1
            | (has_ao as u32) << 2
            // A light filters with PCSS: without one, the blocker search (a uniform
            // branch in `shadow_visibility`) is skipped outright.
            | (plan.shadows.light_shadows.iter().any(|e| e[1] > 0 && e[2] == 3) as u32) << 3;
        if let Some(t) = shadow_table {
            uniform.flags[1] = t.map_slot;
        }
        queue.write_buffer(&state.buffer, 0, bytemuck::bytes_of(&uniform));
        stats.upload_bytes += size_of::<ViewUniform>() as u64;
        stats.draws = (self.scene.draws.len() + self.scene.lightmap_draws.len()) as u32;

        // Frames in flight: wait for the oldest before recording past the limit.
        while state.in_flight.len() >= self.frames_in_flight.max(1) {
            let oldest = state.in_flight.pop_front().expect("non-empty");
            let _ = device.poll(wgpu::PollType::Wait {
                submission_index: Some(oldest),
                timeout: None,
            });
        }
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("frame"),
        });
        if let Some(t) = state.timer.begin_frame(device) {
            state.times = Some(t);
        }
        let count = settings.count_light_evaluations;
        if count {
            self.counters.clear(&mut encoder);
        }

        // Where each running pass writes the display image: the output, unless a
        // later pass reads it, then a pooled texture that pass reads. Such textures
        // (and a second HDR texture) are taken from the pool when their writer runs
        // and handed back right after their reader, so a later pass of the same frame
        // can reuse them.
        let mut display_write: Vec<Option<usize>> = vec![None; g.nodes.len()];
        let mut display_read: Vec<Option<usize>> = vec![None; g.nodes.len()];
        let mut ldr: Vec<Option<Target>> = Vec::new();
        let mut written = None;
        let ldr_key = TextureKey {
            format: self.output_format,
            width: w,
            height: h,
            // Copied from and into by the anti-aliasing blend (the pixels it leaves alone).
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::TEXTURE_BINDING
                | wgpu::TextureUsages::COPY_SRC
                | wgpu::TextureUsages::COPY_DST,
        };
        for &i in &g.order {
            let decl = &g.nodes[i].decl;
            if decl.reads.contains(&Resource::DISPLAY) {
                display_read[i] = written;
            }
            if decl.writes.contains(&Resource::DISPLAY) && g.read_after(i, Resource::DISPLAY) {
                ldr.push(None);
                display_write[i] = Some(ldr.len() - 1);
                written = Some(ldr.len() - 1);
            }
        }
        for &i in &g.order {
            if let Some(k) = display_write[i] {
                ldr[k] = Some(self.pool.acquire(device, "display (intermediate)", ldr_key));
            }
            let version = (
                self.shadows.version,
                self.environment.version,
                self.probes.version,
            );
            if state.group.as_ref().is_none_or(|(v, _)| *v != version) {
                let group = Self::view_group(
                    device,
                    &self.view_layout,
                    &state.buffer,
                    &self.shadows,
                    &self.scene,
                    &self.environment,
                    &self.probes,
                    self.shadow_tables_bound,
                );
                state.group = Some((version, group));
            }
            let decl = &g.nodes[i].decl;
            let rewrites_hdr = decl.reads.contains(&Resource::HDR)
                && decl.writes.contains(&Resource::HDR)
                && !decl.in_place;
            let hdr_out = rewrites_hdr.then(|| self.pool.acquire(device, "hdr", hdr_key(w, h)));
            {
                let display = decl.writes.contains(&Resource::DISPLAY).then(|| {
                    let view = display_write[i]
                        .and_then(|k| ldr[k].as_ref())
                        .map_or(output, |t| &t.view);
                    (view, self.output_format)
                });
                let mut cx = PassContext {
                    device,
                    queue,
                    encoder: &mut encoder,
                    plan: &plan,
                    scene: &self.scene,
                    targets: state.targets.as_ref().expect("created above"),
                    view_layout: &self.view_layout,
                    view_group: &state.group.as_ref().expect("built above").1,
                    view_buffer: &state.buffer,
                    exposure: state.exposure.as_ref(),
                    counters: &self.counters,
                    timer: &mut state.timer,
                    stats: &mut stats,
                    display,
                    display_in: display_read[i]
                        .and_then(|k| ldr[k].as_ref())
                        .map(|t| &t.view),
                    hdr_out: hdr_out.as_ref().map(|t| &t.view),
                };
                let pass: &mut dyn Pass = if i == 0 {
                    &mut self.shadows
                } else {
                    self.passes[i - 1].1.as_mut()
                };
                pass.record(&mut cx);
            }
            if let Some(t) = hdr_out {
                let targets = state.targets.as_mut().expect("created above");
                self.pool.release(targets.swap_hdr(t));
            }
            if let Some(t) = display_read[i].and_then(|k| ldr[k].take()) {
                self.pool.release(t);
            }
        }
        if count {
            self.counters.copy_out(&mut encoder);
        }
        state.timer.resolve(&mut encoder);
        let index = queue.submit([encoder.finish()]);
        self.scene.occlusion = None;
        state.geometry.submitted();
        let count_nonfinite = g.runs("nonfinite_count");
        let wait = self.frames_in_flight == 0 || count || count_nonfinite;
        if wait {
            self.ctx.wait_idle();
        } else {
            state.in_flight.push_back(index);
        }
        state
            .geometry
            .finish_stats(device, wait, &mut stats.geometry);
        stats.tonemap = settings.tonemap.name();
        stats.exposure = match settings.exposure {
            Exposure::Auto(_) => {
                let ev100 = match &mut state.exposure {
                    Some(ex) if wait => ex.read(device),
                    Some(ex) => ex.ev100,
                    None => None,
                };
                ExposureStats {
                    mode: "auto",
                    ev100,
                    multiplier: ev100.map(crate::frame::ev100_to_multiplier),
                }
            }
            e => {
                let m = e.fixed_multiplier().expect("fixed");
                ExposureStats {
                    mode: e.mode_name(),
                    ev100: Some(crate::frame::multiplier_to_ev100(m)),
                    multiplier: Some(m),
                }
            }
        };
        if let Some(t) = state.timer.end_frame(device, wait) {
            state.times = Some(t);
        }
        stats.wall_ms = start.elapsed().as_secs_f64() * 1e3;
        for t in ldr.into_iter().flatten() {
            self.pool.release(t);
        }
        self.pool.end_frame();
        let faults = self.ctx.errors.take();
        if let Some(e) = super::shader_lib::take_errors(device).into_iter().next() {
            self.graph = Some(g);
            return Err(e.into());
        }
        if let Some(e) = RenderError::from_faults(faults) {
            self.graph = Some(g);
            return Err(e);
        }
        for (_, pass) in &mut self.passes {
            pass.after_submit(device, wait, &mut stats);
        }
        if count_nonfinite {
            stats.nonfinite_pixels = self.nonfinite_counter.read(device);
        }
        if count {
            if let Some([(evaluated, useful), transparent]) = self.counters.read_all(device) {
                stats.light_evaluations = Some(evaluated);
                stats.useful_light_evaluations = Some(useful);
                if g.runs("transparent") {
                    stats.transparency.light_evaluations = Some(transparent.0);
                    stats.transparency.useful_light_evaluations = Some(transparent.1);
                }
            }
        }
        let times = state.times.as_ref();
        stats.timings_frames_late = times.map(|t| state.timer.frame() - t.frame);
        stats.passes = pass_stats(&g, times.map_or(&[][..], |t| &t.passes), None);
        stats.passes.insert(0, probe_pass_stats(&stats.probes));
        let drawn = stats.shadow_maps.iter().any(|m| {
            matches!(
                m.state,
                super::stats::ShadowMapState::Rendered | super::stats::ShadowMapState::Restored
            )
        });
        if g.runs("shadows") {
            if !drawn {
                if let Some(p) = stats.passes.iter_mut().find(|p| p.name == "shadows") {
                    p.ran = false;
                    p.reason = Some(
                        "every shadow map was reused from an earlier frame or needs no \
                         drawing (see shadow_maps)"
                            .into(),
                    );
                }
            }
        } else {
            stats.shadow_maps = shadow_plan.skipped.clone();
        }
        stats.shadow_atlas = ShadowAtlasStats {
            rendered: stats.shadow_atlas.rendered,
            reused: stats.shadow_atlas.reused,
            restored: stats.shadow_atlas.restored,
            static_drawn: stats.shadow_atlas.static_drawn,
            triangles: stats.shadow_atlas.triangles,
            triangles_full: stats.shadow_atlas.triangles_full,
            ..shadow_plan.atlas.clone()
        };
        let (scene, lm_draws) = (&self.scene, &self.scene.lightmap_draws);
        stats.instances_drawn =
            scene.draws.iter().map(|d| d.instance_count).sum::<u32>() + lm_draws.len() as u32;
        stats.triangles = scene
            .draws
            .iter()
            .map(|d| d.instance_count as u64 * scene.meshes[d.mesh as usize].index_count as u64 / 3)
            .sum::<u64>()
            + lm_draws
                .iter()
                .map(|d| d.vertex_count as u64 / 3)
                .sum::<u64>();
        stats.target_bytes = state.targets.as_ref().map_or(0, FrameTargets::bytes);
        stats.pool_bytes = self.pool.free_bytes();
        self.graph = Some(g);
        Ok(stats)
    }
}

/// The first [`ViewId`] of a probe capture's six face views (the renderer's own).
pub const PROBE_FACE_VIEW: u32 = u32::MAX - 8;

/// The `probe_capture` entry of the pass list: it runs before the frame's graph (six
/// frames of its own per captured probe), or why it did not.
fn probe_pass_stats(p: &super::passes::probes::ProbeFrameStats) -> PassStats {
    let captured: Vec<&super::passes::probes::ProbeStats> =
        p.probes.iter().filter(|s| s.captured).collect();
    let reason = if !captured.is_empty() {
        None
    } else if let Some(r) = &p.reason {
        Some(r.clone())
    } else {
        Some("no probe needed a capture this frame (see probes)".into())
    };
    PassStats {
        name: "probe_capture",
        ran: reason.is_none(),
        reason,
        ms: (!captured.is_empty()).then(|| captured.iter().filter_map(|s| s.capture_ms).sum()),
    }
}

/// Whether the frame draws a material with an emissive texture (and so has the
/// G-buffer's emission target).
fn frame_has_emission(frame: &FrameData) -> bool {
    frame
        .assets
        .materials
        .iter()
        .any(|m| m.emissive_texture.is_some() && !m.unlit)
}

/// The frame's passes as the stats list them: every node in frame order, a node with
/// sub-passes as those, each run or not with the reason, timed from `times` by name.
/// A name two nodes report (the shadow stencil of tiled and clustered lighting) is
/// listed once, from the node that ran.
fn pass_stats(
    g: &CompiledGraph,
    times: &[(&'static str, f64)],
    everything_skipped: Option<&str>,
) -> Vec<PassStats> {
    let mut out: Vec<(PassStats, bool)> = Vec::new();
    for (i, node) in g.nodes.iter().enumerate() {
        let node_reason = everything_skipped
            .map(String::from)
            .or_else(|| g.dropped[i].as_ref().map(ToString::to_string));
        let node_runs = node_reason.is_none();
        let own = [(node.name, None)];
        let entries = if node.decl.subpasses.is_empty() {
            &own[..]
        } else {
            &node.decl.subpasses[..]
        };
        for (name, skip) in entries {
            let reason = node_reason.clone().or_else(|| skip.clone());
            let ran = reason.is_none();
            let entry = PassStats {
                name,
                ran,
                reason,
                ms: if ran {
                    times.iter().find(|(n, _)| n == name).map(|t| t.1)
                } else {
                    None
                },
            };
            match out.iter_mut().find(|(p, _)| p.name == *name) {
                Some(existing) if node_runs && !existing.1 => *existing = (entry, node_runs),
                Some(_) => {}
                None => out.push((entry, node_runs)),
            }
        }
    }
    out.into_iter().map(|(p, _)| p).collect()
}

/// The baked cube the frame's lightmaps carry for `probe` (same name, baked where it
/// stands, of the capture size), or why one of its name is not used.
fn baked_cube<'f>(
    frame: &'f FrameData,
    probe: &crate::probes::ReflectionProbe,
) -> (Option<&'f crate::frame::BakedProbeCube>, Option<String>) {
    let Some(b) = frame
        .lightmaps
        .as_ref()
        .and_then(|l| l.probes.iter().find(|b| b.name == probe.name))
    else {
        return (None, None);
    };
    if b.position.distance(probe.position) > 1e-4 {
        return (
            None,
            Some(format!(
                "its baked cube {} was baked at {:?}, the probe is at {:?}: captured instead",
                b.file,
                b.position.to_array(),
                probe.position.to_array()
            )),
        );
    }
    let texels = 6 * 4 * (crate::probes::CAPTURE_SIZE * crate::probes::CAPTURE_SIZE) as usize;
    if b.size != crate::probes::CAPTURE_SIZE || b.texels.len() != texels {
        return (
            None,
            Some(format!(
                "its baked cube {} has {}x{} faces, the capture's are {}x{}: captured instead",
                b.file,
                b.size,
                b.size,
                crate::probes::CAPTURE_SIZE,
                crate::probes::CAPTURE_SIZE
            )),
        );
    }
    (Some(b), None)
}
