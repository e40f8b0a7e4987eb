//! The frame: shadow maps → G-buffer → lighting (by the chosen method) → tonemap, or a
//! debug view.
//! Every pass is reported in [`FrameStats`] as run or skipped, with the reason.

use super::context::GpuContext;
use super::counters::LightCounters;
use super::gpu_types::ViewUniform;
use super::passes::clustered::{Grid, LightListPass, shadow_tiles_skip};
use super::passes::{
    ShadeTarget, debug_view::DebugViewPass, forward::ForwardPass, forward_lists::ForwardListsPass,
    gbuffer::GBufferPass, lighting::LightingPass, lighting_flags, multipass::MultipassPass,
    shadows::ShadowPass, shadows::ShadowPlan, tonemap::TonemapPass, uniform_entry,
    volumes::VolumesPass, with_lightmaps,
};
use super::scene_gpu::SceneGpu;
use super::stats::{FrameStats, PassStats};
use super::targets::FrameTargets;
use super::timing::GpuTimer;
use crate::frame::{DebugView, FrameData, LightType, LightingMethod};
use std::time::Instant;

/// Renders [`FrameData`] into a colour target of the format given at creation.
#[derive(Debug)]
pub struct Renderer {
    ctx: GpuContext,
    output_format: wgpu::TextureFormat,
    view_buffer: wgpu::Buffer,
    view_layout: wgpu::BindGroupLayout,
    /// The view uniform and the shadow resources, rebuilt when the latter change.
    view_group: (u64, wgpu::BindGroup),
    shadows: ShadowPass,
    gbuffer: GBufferPass,
    forward: ForwardPass,
    forward_lists: ForwardListsPass,
    multipass: MultipassPass,
    lighting: LightingPass,
    volumes: VolumesPass,
    tiled: LightListPass,
    clustered: LightListPass,
    tonemap: TonemapPass,
    debug_view: DebugViewPass,
    counters: LightCounters,
    scene: SceneGpu,
    targets: Option<FrameTargets>,
    targets_version: u64,
    timer: GpuTimer,
    /// Write the HDR target every frame (see [`Renderer::set_keep_hdr`]).
    keep_hdr: bool,
    /// Whether the last frame left its radiance in the HDR target.
    hdr_kept: bool,
}

/// Passes in frame order.
const PASSES: [&str; 19] = [
    "shadows",
    "gbuffer",
    // The G-buffer's baked target and lightmapped-instance pipeline (part of the
    // `gbuffer` pass and its time), run only in frames with lightmaps.
    "gbuffer_baked",
    // Marks the tiles shadow-mapped lights reach, so the light-list shading runs its
    // shadow code only there (drawn inside the `tile_cull` / `cluster_assign` pass).
    "shadow_stencil",
    "forward",
    "forward_lists",
    "depth_prepass",
    "multipass_lights",
    "multipass_resolve",
    "lighting",
    "volume_base",
    "volume_lights",
    "volume_resolve",
    "tile_cull",
    "tiled_lighting",
    "cluster_assign",
    "clustered_lighting",
    "tonemap",
    "debug_view",
];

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
fn shader_specialisations(lights: usize, light_ubo: bool, point_lights_only: bool) -> Vec<String> {
    let cap = super::passes::LIGHT_UBO_CAPACITY;
    let mut out = vec![if light_ubo {
        format!("LIGHT_UBO: {lights} lights fit the uniform light table ({cap}); shading reads it")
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
    /// Builds the passes up front; shader variants compile on first use.
    pub fn new(ctx: &GpuContext, output_format: wgpu::TextureFormat) -> Renderer {
        let device = &ctx.device;
        let fragment = wgpu::ShaderStages::FRAGMENT;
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
            ],
        });
        let view_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("view"),
            size: size_of::<ViewUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let shadows = ShadowPass::new(device);
        let scene = SceneGpu::new(device, &ctx.queue);
        let view_group = (
            shadows.version,
            Self::view_group(device, &view_layout, &view_buffer, &shadows, &scene),
        );
        Renderer {
            gbuffer: GBufferPass::new(device, &view_layout),
            forward: ForwardPass::new(device, &view_layout),
            forward_lists: ForwardListsPass::new(device, &view_layout),
            multipass: MultipassPass::new(device, &view_layout, ctx.float32_blendable),
            lighting: LightingPass::new(device, &view_layout),
            volumes: VolumesPass::new(device, &view_layout, ctx.float32_blendable),
            tiled: LightListPass::new(device, &view_layout, Grid::Tiles),
            clustered: LightListPass::new(device, &view_layout, Grid::Clusters),
            tonemap: TonemapPass::new(device, &view_layout, output_format),
            debug_view: DebugViewPass::new(device, &view_layout, output_format),
            counters: LightCounters::new(device),
            scene,
            targets: None,
            targets_version: 0,
            timer: GpuTimer::new(ctx),
            keep_hdr: false,
            hdr_kept: false,
            view_buffer,
            view_layout,
            view_group,
            shadows,
            output_format,
            ctx: ctx.clone(),
        }
    }

    fn view_group(
        device: &wgpu::Device,
        layout: &wgpu::BindGroupLayout,
        view_buffer: &wgpu::Buffer,
        shadows: &ShadowPass,
        scene: &SceneGpu,
    ) -> wgpu::BindGroup {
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
                    resource: scene.light_ubo.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 4,
                    resource: shadows.maps.buffer.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 5,
                    resource: shadows.light_shadows.buffer.as_entire_binding(),
                },
            ],
        })
    }

    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    pub fn output_format(&self) -> wgpu::TextureFormat {
        self.output_format
    }

    /// The G-buffer and HDR target of the last frame.
    pub fn targets(&self) -> Option<&FrameTargets> {
        self.targets.as_ref()
    }

    /// Keep the lit radiance in the HDR target for reading back. Off by default: then
    /// the full-screen deferred methods tonemap in their lighting shader and write the
    /// output directly, and the tonemap pass is skipped.
    pub fn set_keep_hdr(&mut self, keep: bool) {
        self.keep_hdr = keep;
    }

    /// Whether the last frame's radiance is in the HDR target (lit views only).
    pub fn hdr_kept(&self) -> bool {
        self.hdr_kept
    }

    /// Whether the frame's lighting pass tonemaps into the output itself: a lit final
    /// view by a full-screen deferred method, with nothing to read the HDR target.
    fn fuses_tonemap(&self, frame: &FrameData, method: LightingMethod) -> bool {
        !self.keep_hdr
            && frame.view.settings.debug_view == DebugView::Final
            && matches!(
                method,
                LightingMethod::DeferredNaive
                    | LightingMethod::DeferredTiled
                    | LightingMethod::DeferredClustered
            )
    }

    /// Why each pass does not run this frame (`None`: it runs).
    /// `resolves`: the additive methods accumulate in f32 and resolve into HDR.
    /// `fused`: the lighting pass tonemaps into the output ([`Self::fuses_tonemap`]).
    fn plan(
        frame: &FrameData,
        method: LightingMethod,
        resolves: bool,
        shadows: &ShadowPlan,
        fused: bool,
    ) -> Vec<(&'static str, Option<String>)> {
        let no_resolve = || {
            (!resolves).then(|| {
                "the adapter cannot blend Rgba32Float: lights add into the f16 HDR target \
                 directly"
                    .to_string()
            })
        };
        let debug = frame.view.settings.debug_view;
        let lit = matches!(debug, DebugView::Final | DebugView::LightHeatmap);
        let lit_skip =
            (!lit).then(|| format!("debug view `{}` replaces the lit image", debug.name()));
        let method_pass = |name: &str| match (&lit_skip, method) {
            (Some(r), _) => Some(r.clone()),
            (None, LightingMethod::ForwardNaive) if name == "forward" => None,
            (None, LightingMethod::ForwardLists) if name == "forward_lists" => None,
            (None, LightingMethod::ForwardMultipass) if name == "multipass_resolve" => no_resolve(),
            (None, LightingMethod::ForwardMultipass)
                if name == "depth_prepass" || name == "multipass_lights" =>
            {
                None
            }
            (None, LightingMethod::DeferredNaive) if name == "lighting" => None,
            (None, LightingMethod::DeferredVolumes) if name == "volume_resolve" => no_resolve(),
            (None, LightingMethod::DeferredVolumes)
                if name == "volume_base" || name == "volume_lights" =>
            {
                None
            }
            (None, LightingMethod::DeferredTiled)
                if name == "tile_cull" || name == "tiled_lighting" =>
            {
                None
            }
            (None, LightingMethod::DeferredClustered)
                if name == "cluster_assign" || name == "clustered_lighting" =>
            {
                None
            }
            (None, m) => Some(format!("lighting method is {}", m.name())),
        };
        PASSES
            .iter()
            .map(|&name| {
                let skip = match name {
                    "gbuffer" if lit && !method.is_deferred() => Some(format!(
                        "lighting method {} shades while rasterising; the G-buffer is \
                         only filled for a G-buffer debug view",
                        method.name()
                    )),
                    "gbuffer" => None,
                    "shadows" => lit_skip.clone().or_else(|| {
                        if !shadows.any_requested {
                            Some("no light casts shadows".into())
                        } else if !shadows.samples() {
                            Some("no shadow-casting light needs a map (see shadow_maps)".into())
                        } else {
                            None
                        }
                    }),
                    "gbuffer_baked" if frame.lightmaps.is_none() => Some(
                        "the frame has no lightmaps: the G-buffer has no baked target".to_string(),
                    ),
                    "gbuffer_baked" => None,
                    "shadow_stencil" => lit_skip.clone().or_else(|| {
                        if !shadows.samples() {
                            Some("no light samples a shadow map".into())
                        } else if !matches!(
                            method,
                            LightingMethod::DeferredTiled | LightingMethod::DeferredClustered
                        ) {
                            Some(format!(
                                "{} has no light lists to flag tiles from",
                                method.name()
                            ))
                        } else {
                            shadow_tiles_skip(frame, &shadows.light_shadows)
                        }
                    }),
                    "tonemap" => lit_skip.clone().or_else(|| {
                        fused.then(|| {
                            "the lighting pass tonemaps into the output: nothing reads \
                             the HDR target (Renderer::set_keep_hdr)"
                                .to_string()
                        })
                    }),
                    "debug_view" => lit.then(|| format!("the `{}` view is lit", debug.name())),
                    other => method_pass(other),
                };
                (name, skip)
            })
            .collect()
    }

    /// Renders one frame into `output` and waits for the GPU to finish it.
    pub fn render(&mut self, frame: &FrameData, output: &wgpu::TextureView) -> FrameStats {
        let start = Instant::now();
        let (w, h) = (frame.view.width, frame.view.height);
        let (mut method, mut method_reason) = resolve_method(frame);
        if !implemented(method) {
            method_reason = format!(
                "{} is not implemented yet; deferred-naive shades instead",
                method.name()
            );
            method = LightingMethod::DeferredNaive;
        }
        if let Some((m, reason)) = lightmap_fallback(frame, method) {
            method = m;
            method_reason = reason;
        }
        let has_lightmaps = frame.lightmaps.is_some();
        let mut stats = FrameStats {
            width: w,
            height: h,
            gbuffer_bytes_per_pixel: if has_lightmaps {
                super::gbuffer::BYTES_PER_PIXEL_LIGHTMAPS
            } else {
                super::gbuffer::BYTES_PER_PIXEL
            },
            lights: frame.lights.len() as u32,
            method: method.name(),
            method_reason,
            ..Default::default()
        };
        let resolves = match method {
            LightingMethod::ForwardMultipass => self.multipass.resolves(),
            _ => self.volumes.resolves(),
        };
        let shadow_plan = self.shadows.plan(frame);
        let fused = self.fuses_tonemap(frame, method);
        let plan = Self::plan(frame, method, resolves, &shadow_plan, fused);
        // The tonemap pass runs exactly when a lit frame leaves its radiance in HDR.
        self.hdr_kept = plan
            .iter()
            .any(|(n, skip)| *n == "tonemap" && skip.is_none());
        if w == 0 || h == 0 {
            self.hdr_kept = false;
            stats.passes = plan
                .iter()
                .map(|(name, _)| PassStats {
                    name,
                    ran: false,
                    reason: Some("zero-sized output (minimised window)".into()),
                    ms: None,
                })
                .collect();
            return stats;
        }
        let device = &self.ctx.device;
        if self
            .targets
            .as_ref()
            .is_none_or(|t| (t.width, t.height) != (w, h))
        {
            self.targets = Some(FrameTargets::new(device, w, h));
            self.targets_version += 1;
        }
        if self
            .targets
            .as_mut()
            .is_some_and(|t| t.set_baked(device, has_lightmaps))
        {
            self.targets_version += 1;
        }
        stats.upload_bytes = self.scene.sync(device, &self.ctx.queue, frame);
        stats.lightmapped_instances = self.scene.lightmapped_instances();
        stats.lightmaps_ignored = self.scene.lightmaps_ignored.clone();
        let uniform = ViewUniform::new(
            &frame.view,
            self.scene.light_count,
            self.scene.material_count,
            frame.visible_depth_range(),
        );
        self.ctx
            .queue
            .write_buffer(&self.view_buffer, 0, bytemuck::bytes_of(&uniform));
        stats.upload_bytes += size_of::<ViewUniform>() as u64;

        let settings = &frame.view.settings;
        let count = settings.count_light_evaluations;
        let heatmap = settings.debug_view == DebugView::LightHeatmap;
        let shadows_run = plan
            .iter()
            .any(|(n, skip)| *n == "shadows" && skip.is_none());
        let light_ubo = frame.lights.len() <= super::passes::LIGHT_UBO_CAPACITY;
        let point_lights_only = frame
            .lights
            .iter()
            .all(|l| l.ty == crate::frame::LightType::Point);
        let mut flags = lighting_flags(
            count,
            heatmap,
            shadows_run && shadow_plan.samples(),
            light_ubo,
            point_lights_only,
            frame.lights.is_empty(),
        );
        stats.shader_specialisations =
            shader_specialisations(frame.lights.len(), light_ubo, point_lights_only);
        if has_lightmaps && method.is_deferred() {
            flags = with_lightmaps(flags);
        }
        // The shadow stencil: the SHADOWS variant only where a shadow-mapped light is
        // listed.
        let split = plan
            .iter()
            .any(|(n, skip)| *n == "shadow_stencil" && skip.is_none());
        if flags.contains(&"SHADOWS") {
            stats.shader_specialisations.push(if split {
                "SHADOWS on shadow-stencil tiles only: tiles whose light lists hold no \
                 shadow-mapped light run the variant without shadow code"
                    .into()
            } else {
                "SHADOWS on every pixel (see the shadow_stencil pass)".into()
            });
        }
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("frame"),
        });
        self.timer.begin_frame();
        let mut shadow_slot = None;
        let mut shadows_drawn = false;
        if shadows_run {
            let (maps, bytes, slot) = self.shadows.run(
                device,
                &self.ctx.queue,
                &mut encoder,
                frame,
                &self.scene,
                &shadow_plan,
                &mut self.timer,
            );
            stats.upload_bytes += bytes;
            shadows_drawn = maps
                .iter()
                .any(|m| m.state == super::stats::ShadowMapState::Rendered);
            stats.shadow_maps = maps;
            shadow_slot = slot;
        } else {
            stats.shadow_maps = shadow_plan.skipped.clone();
        }
        if self.view_group.0 != self.shadows.version {
            self.view_group = (
                self.shadows.version,
                Self::view_group(
                    device,
                    &self.view_layout,
                    &self.view_buffer,
                    &self.shadows,
                    &self.scene,
                ),
            );
        }
        let targets = self.targets.as_ref().expect("created above");
        let (tv, view_group, scene, counters) = (
            self.targets_version,
            &self.view_group.1,
            &self.scene,
            &self.counters,
        );
        let shade_target = if fused {
            ShadeTarget::Display(output, self.output_format)
        } else {
            ShadeTarget::Hdr
        };
        if count {
            counters.clear(&mut encoder);
        }
        let mut slots: Vec<Option<u32>> = vec![None; plan.len()];
        for (i, (name, skip)) in plan.iter().enumerate() {
            if skip.is_some() {
                continue;
            }
            slots[i] = match *name {
                "shadows" => shadow_slot,
                "gbuffer" => {
                    let (ts, slot) = self.timer.pass_writes();
                    self.gbuffer
                        .run(device, &mut encoder, view_group, scene, targets, ts);
                    slot
                }
                "forward_lists" => {
                    let (ts, slot) = self.timer.pass_writes();
                    stats.upload_bytes += self.forward_lists.run(
                        device,
                        &self.ctx.queue,
                        &mut encoder,
                        view_group,
                        frame,
                        scene,
                        targets,
                        counters,
                        flags,
                        ts,
                    );
                    slot
                }
                "depth_prepass" => {
                    let ([depth, lights, resolve], bytes) = self.multipass.run(
                        device,
                        &self.ctx.queue,
                        &mut encoder,
                        view_group,
                        frame,
                        scene,
                        targets,
                        tv,
                        counters,
                        flags,
                        &mut self.timer,
                    );
                    stats.upload_bytes += bytes;
                    slots[i + 1] = lights;
                    slots[i + 2] = resolve;
                    depth
                }
                "forward" => {
                    let (ts, slot) = self.timer.pass_writes();
                    self.forward.run(
                        device,
                        &mut encoder,
                        view_group,
                        scene,
                        targets,
                        counters,
                        flags,
                        ts,
                    );
                    slot
                }
                "lighting" => {
                    let (ts, slot) = self.timer.pass_writes();
                    self.lighting.run(
                        device,
                        &mut encoder,
                        view_group,
                        scene,
                        targets,
                        tv,
                        counters,
                        flags,
                        shade_target,
                        ts,
                    );
                    slot
                }
                "tile_cull" | "cluster_assign" => {
                    let pass = if *name == "tile_cull" {
                        &mut self.tiled
                    } else {
                        &mut self.clustered
                    };
                    let [cull, stencil, shade] = pass.run(
                        device,
                        &mut encoder,
                        view_group,
                        scene,
                        targets,
                        tv,
                        counters,
                        flags,
                        shade_target,
                        split,
                        &mut self.timer,
                    );
                    slots[i + 1] = shade;
                    if let Some(k) = plan.iter().position(|(n, _)| *n == "shadow_stencil") {
                        slots[k] = stencil;
                    }
                    cull
                }
                "volume_base" => {
                    let ([base, lights, resolve], bytes) = self.volumes.run(
                        device,
                        &self.ctx.queue,
                        &mut encoder,
                        view_group,
                        frame,
                        scene,
                        targets,
                        tv,
                        counters,
                        flags,
                        &mut self.timer,
                    );
                    stats.upload_bytes += bytes;
                    slots[i + 1] = lights;
                    slots[i + 2] = resolve;
                    base
                }
                "tiled_lighting" | "clustered_lighting" | "volume_lights" | "volume_resolve"
                | "multipass_lights" | "multipass_resolve" => slots[i],
                // Drawn inside the `gbuffer` pass.
                "gbuffer_baked" => None,
                // Drawn inside the `tile_cull` / `cluster_assign` pass.
                "shadow_stencil" => slots[i],
                "tonemap" => {
                    let (ts, slot) = self.timer.pass_writes();
                    // Volumes sum evaluated-light counts under the heat map; the
                    // tonemap pass colours the sum.
                    let counts = matches!(
                        method,
                        LightingMethod::DeferredVolumes | LightingMethod::ForwardMultipass
                    ) && settings.debug_view == DebugView::LightHeatmap;
                    self.tonemap.run(
                        device,
                        &mut encoder,
                        view_group,
                        targets,
                        tv,
                        output,
                        counts,
                        ts,
                    );
                    slot
                }
                "debug_view" => {
                    let (ts, slot) = self.timer.pass_writes();
                    self.debug_view
                        .run(device, &mut encoder, view_group, targets, tv, output, ts);
                    slot
                }
                other => unreachable!("pass `{other}` planned but not wired"),
            };
        }
        if count {
            counters.copy_out(&mut encoder);
        }
        self.timer.resolve(&mut encoder);
        self.ctx.queue.submit([encoder.finish()]);
        self.ctx.wait_idle();
        stats.wall_ms = start.elapsed().as_secs_f64() * 1e3;
        let times = self.timer.read(device);
        if count {
            if let Some((evaluated, useful)) = self.counters.read(device) {
                stats.light_evaluations = Some(evaluated);
                stats.useful_light_evaluations = Some(useful);
            }
        }
        stats.passes = plan
            .into_iter()
            .zip(slots)
            .map(|((name, skip), slot)| PassStats {
                name,
                ran: skip.is_none(),
                reason: skip,
                ms: slot.and_then(|s| times.get(s as usize).copied()),
            })
            .collect();
        if shadows_run
            && !shadows_drawn
            && let Some(p) = stats.passes.iter_mut().find(|p| p.name == "shadows")
        {
            p.ran = false;
            p.reason = Some(
                "every shadow map was reused from an earlier frame or needs no drawing \
                 (see shadow_maps)"
                    .into(),
            );
        }
        let ran = |name| stats.passes.iter().any(|p| p.name == name && p.ran);
        let lm_draws = &self.scene.lightmap_draws;
        stats.draws = if ran("forward_lists") {
            self.forward_lists.draw_count()
        } else if ran("depth_prepass") {
            self.multipass.draw_count()
        } else {
            self.scene.draws.len() + lm_draws.len()
        } as u32;
        stats.instances_drawn = self
            .scene
            .draws
            .iter()
            .map(|d| d.instance_count)
            .sum::<u32>()
            + lm_draws.len() as u32;
        stats.triangles = self
            .scene
            .draws
            .iter()
            .map(|d| {
                d.instance_count as u64 * self.scene.meshes[d.mesh as usize].index_count as u64 / 3
            })
            .sum::<u64>()
            + lm_draws
                .iter()
                .map(|d| d.vertex_count as u64 / 3)
                .sum::<u64>();
        stats
    }
}
