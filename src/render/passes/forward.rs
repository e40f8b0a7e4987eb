//! Forward lighting, naive: the visible instances are rasterised straight into the HDR
//! target, each fragment shading every light. Same vertex stage, instance and material
//! data as the G-buffer pass; the shading is `common/shade.wgsl`, shared with deferred.

use super::gbuffer::{
    INSTANCE_VERTEX_BUFFER, base_color_sampler, depth_state, draw_instances, for_kind,
    instance_pipelines, kind_table, material_groups, material_layout, prepare_kinds,
};
use super::{Variants, buffer_entry, storage_entry, storage_rw_entry};
use crate::frame::LightingMethod;
use crate::render::counters::LightCounters;
use crate::render::gpu_types::BACKGROUND;
use crate::render::graph::PassDecl;
use crate::render::graph::pass::{FramePlan, Pass, PassContext};
use crate::render::scene_gpu::SceneGpu;
use crate::render::shader_lib::ShaderVariant;
use crate::render::targets::HDR_FORMAT;

pub const PATH: &str = "forward/forward.wgsl";

/// What a forward pass clears colour to: the background, black under the heat map.
pub(crate) fn clear_color(flags: &[&str]) -> wgpu::Color {
    if flags.contains(&"HEATMAP") {
        wgpu::Color::BLACK
    } else {
        wgpu::Color {
            r: BACKGROUND.x as f64,
            g: BACKGROUND.y as f64,
            b: BACKGROUND.z as f64,
            a: 1.0,
        }
    }
}

/// The environment's sky behind a forward method's geometry: drawn last in its colour
/// pass, where no draw wrote depth (`sky_fs` in forward/forward.wgsl). Frames without
/// an environment keep the cleared background and build none of it.
#[derive(Debug, Default)]
pub(crate) struct ForwardSky {
    pipelines: std::collections::HashMap<
        (&'static [&'static str], wgpu::TextureFormat),
        wgpu::RenderPipeline,
    >,
}

impl ForwardSky {
    fn wanted(flags: &[&str]) -> bool {
        flags.contains(&"ENVIRONMENT") && !flags.contains(&"HEATMAP")
    }

    /// Builds the pipeline of `flags` (the frame's lighting flags) into `format`.
    pub fn prepare(
        &mut self,
        device: &wgpu::Device,
        view_layout: &wgpu::BindGroupLayout,
        flags: &'static [&'static str],
        format: wgpu::TextureFormat,
    ) {
        if Self::wanted(flags) {
            self.pipelines.entry((flags, format)).or_insert_with(|| {
                super::sky_pipeline(
                    device,
                    &ShaderVariant::new(PATH, flags),
                    &[view_layout],
                    format,
                    "sky_fs",
                )
            });
        }
    }

    /// Draws the sky into `pass` (group 0, the view, already bound); nothing without
    /// an environment.
    pub fn draw(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        flags: &'static [&'static str],
        format: wgpu::TextureFormat,
    ) {
        if let Some(p) = self.pipelines.get(&(flags, format)) {
            pass.set_pipeline(p);
            pass.draw(0..3, 0..1);
        }
    }
}

/// Groups 1 and 2 of a forward instance pass: its instance table (vertex stage,
/// binding 0), the material table, lights and counters (3, 4, 5), any further storage
/// buffers the pass reads in its fragment stage (6, ...), and per-material textures.
/// Bind groups are rebuilt only when a buffer is reallocated.
#[derive(Debug)]
pub(crate) struct ForwardBindings {
    label: &'static str,
    layout: wgpu::BindGroupLayout,
    material_layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    group: Option<((u64, u64), wgpu::BindGroup)>,
    material_groups: Option<(u64, Vec<wgpu::BindGroup>)>,
    /// The instance table, also vertex buffer 1 (per-instance attributes).
    instances: Option<wgpu::Buffer>,
}

impl ForwardBindings {
    /// `extra`: how many fragment-stage storage buffers follow binding 5.
    pub fn new(device: &wgpu::Device, label: &'static str, extra: u32) -> ForwardBindings {
        let fragment = wgpu::ShaderStages::FRAGMENT;
        let mut entries = vec![
            storage_entry(0, wgpu::ShaderStages::VERTEX),
            storage_entry(3, wgpu::ShaderStages::VERTEX_FRAGMENT),
            storage_entry(4, fragment),
            storage_rw_entry(5, fragment),
        ];
        entries.extend((0..extra).map(|k| storage_entry(6 + k, fragment)));
        ForwardBindings {
            label,
            layout: device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(label),
                entries: &entries,
            }),
            material_layout: material_layout(device),
            sampler: base_color_sampler(device),
            group: None,
            material_groups: None,
            instances: None,
        }
    }

    /// Groups 1 and 2, for the pipeline layout after the view's group 0.
    pub fn layouts(&self) -> [&wgpu::BindGroupLayout; 2] {
        [&self.layout, &self.material_layout]
    }

    /// Builds the groups for these buffers; `version` changes whenever the pass
    /// reallocates `instances` or one of `extra`.
    pub fn prepare(
        &mut self,
        device: &wgpu::Device,
        scene: &SceneGpu,
        counters: &LightCounters,
        instances: &wgpu::Buffer,
        extra: &[&wgpu::Buffer],
        version: u64,
    ) {
        let key = (scene.bindings_version, version);
        if self.group.as_ref().map(|g| g.0) != Some(key) {
            let mut entries = vec![
                buffer_entry(0, instances),
                buffer_entry(3, &scene.materials.buffer),
                buffer_entry(4, &scene.lights.buffer),
                buffer_entry(5, &counters.buffer),
            ];
            entries.extend(
                extra
                    .iter()
                    .enumerate()
                    .map(|(k, b)| buffer_entry(6 + k as u32, b)),
            );
            let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(self.label),
                layout: &self.layout,
                entries: &entries,
            });
            self.group = Some((key, group));
            self.instances = Some(instances.clone());
        }
        let v = scene.bindings_version;
        if self.material_groups.as_ref().map(|g| g.0) != Some(v) {
            let groups = material_groups(device, &self.material_layout, &self.sampler, scene);
            self.material_groups = Some((v, groups));
        }
    }

    /// Sets groups 0 (the view) and 1 and the instance vertex buffer; returns the
    /// per-material groups for group 2.
    pub fn bind(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        view_group: &wgpu::BindGroup,
    ) -> &[wgpu::BindGroup] {
        pass.set_bind_group(0, view_group, &[]);
        pass.set_bind_group(1, &self.group.as_ref().expect("prepared").1, &[]);
        let instances = self.instances.as_ref().expect("prepared");
        pass.set_vertex_buffer(INSTANCE_VERTEX_BUFFER, instances.slice(..));
        &self.material_groups.as_ref().expect("prepared").1
    }
}

/// A render pass into `color` (cleared to `clear`, or loaded when `None`) with the
/// depth buffer cleared (`depth_write`) or attached read-only.
pub(crate) fn begin_instance_pass<'e>(
    encoder: &'e mut wgpu::CommandEncoder,
    label: &str,
    color: &wgpu::TextureView,
    clear: Option<wgpu::Color>,
    depth: &wgpu::TextureView,
    depth_write: bool,
    timestamps: Option<wgpu::RenderPassTimestampWrites<'_>>,
) -> wgpu::RenderPass<'e> {
    encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view: color,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations {
                load: clear.map_or(wgpu::LoadOp::Load, wgpu::LoadOp::Clear),
                store: wgpu::StoreOp::Store,
            },
        })],
        depth_stencil_attachment: Some(if depth_write {
            super::cleared_depth(depth)
        } else {
            wgpu::RenderPassDepthStencilAttachment {
                view: depth,
                depth_ops: None,
                stencil_ops: None,
            }
        }),
        timestamp_writes: timestamps,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}

#[derive(Debug)]
pub struct ForwardPass {
    view_layout: wgpu::BindGroupLayout,
    bindings: ForwardBindings,
    pipelines: Variants<super::gbuffer::InstancePipelines>,
    sky: ForwardSky,
}

impl ForwardPass {
    pub fn new(device: &wgpu::Device, view_layout: &wgpu::BindGroupLayout) -> ForwardPass {
        ForwardPass {
            view_layout: view_layout.clone(),
            bindings: ForwardBindings::new(device, "forward.scene", 0),
            pipelines: Variants::default(),
            sky: ForwardSky::default(),
        }
    }

    /// Clears depth and the HDR target (to the background, black for the heat map) and
    /// shades the scene's draws into it with depth test Greater and depth write.
    #[allow(clippy::too_many_arguments)]
    fn run(&mut self, cx: &mut PassContext<'_>) {
        let timestamps = cx.timer.pass_writes("forward");
        // The view's levels of detail (`render::geometry`), when it draws any.
        let (instances, draws, version) = if cx.scene.gbuffer_reduced {
            let s = cx.scene;
            let v = 1 + 2 * s.gbuffer_instances_version;
            (&s.gbuffer_instances.buffer, &s.gbuffer_draws, v)
        } else {
            (&cx.scene.instances.buffer, &cx.scene.draws, 0)
        };
        self.bindings
            .prepare(cx.device, cx.scene, cx.counters, instances, &[], version);
        let [scene_layout, material_layout] = self.bindings.layouts();
        let layouts = [&self.view_layout, scene_layout, material_layout];
        let flags = cx.plan.flags;
        let key = |kind| super::with_flags(flags, kind);
        prepare_kinds(&mut self.pipelines, cx.scene, key, |f| {
            instance_pipelines(
                cx.device,
                &ShaderVariant::new(PATH, f),
                &layouts,
                Some(("fs", &[Some(HDR_FORMAT.into())])),
                depth_state(wgpu::CompareFunction::Greater, true),
            )
        });
        self.sky
            .prepare(cx.device, &self.view_layout, flags, HDR_FORMAT);
        let mut pass = begin_instance_pass(
            cx.encoder,
            "forward",
            &cx.targets.hdr().view,
            Some(clear_color(cx.plan.flags)),
            &cx.targets.depth.view,
            true,
            timestamps,
        );
        let groups = self.bindings.bind(&mut pass, cx.view_group);
        let table = kind_table(&self.pipelines, cx.scene, key);
        draw_instances(&mut pass, cx.scene, draws, |k| for_kind(&table, k), groups);
        self.sky.draw(&mut pass, flags, HDR_FORMAT);
    }
}

impl Pass for ForwardPass {
    fn name(&self) -> &'static str {
        "forward"
    }

    fn declare(&self, plan: &FramePlan<'_>) -> PassDecl {
        plan.forward_decl(LightingMethod::ForwardNaive)
    }

    fn record(&mut self, cx: &mut PassContext<'_>) {
        self.run(cx);
    }
}
