//! Forward lighting, naive: the visible instances are rasterised straight into the HDR
//! target, each fragment shading every light. Same vertex stage, instance and material
//! data as the G-buffer pass; the shading is `common/shade.wgsl`, shared with deferred.

use super::gbuffer::{
    base_color_sampler, depth_state, draw_instances, instance_pipelines, material_groups,
    material_layout,
};
use super::{Variants, buffer_entry, storage_entry, storage_rw_entry};
use crate::render::counters::LightCounters;
use crate::render::gpu_types::BACKGROUND;
use crate::render::scene_gpu::SceneGpu;
use crate::render::shader_lib::ShaderVariant;
use crate::render::targets::{FrameTargets, HDR_FORMAT};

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

#[derive(Debug)]
pub struct ForwardPass {
    view_layout: wgpu::BindGroupLayout,
    /// Instances (vertex), materials, lights, counters (fragment) at 0, 3, 4, 5.
    scene_layout: wgpu::BindGroupLayout,
    material_layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    pipelines: Variants<[wgpu::RenderPipeline; 2]>,
    scene_group: Option<(u64, wgpu::BindGroup)>,
    material_groups: Option<(u64, Vec<wgpu::BindGroup>)>,
}

impl ForwardPass {
    pub fn new(device: &wgpu::Device, view_layout: &wgpu::BindGroupLayout) -> ForwardPass {
        let fragment = wgpu::ShaderStages::FRAGMENT;
        let scene_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("forward.scene"),
            entries: &[
                storage_entry(0, wgpu::ShaderStages::VERTEX),
                storage_entry(3, wgpu::ShaderStages::VERTEX_FRAGMENT),
                storage_entry(4, fragment),
                storage_rw_entry(5, fragment),
            ],
        });
        ForwardPass {
            view_layout: view_layout.clone(),
            scene_layout,
            material_layout: material_layout(device),
            sampler: base_color_sampler(device),
            pipelines: Variants::default(),
            scene_group: None,
            material_groups: None,
        }
    }

    fn prepare(&mut self, device: &wgpu::Device, scene: &SceneGpu, counters: &LightCounters) {
        let v = scene.bindings_version;
        if self.scene_group.as_ref().map(|g| g.0) != Some(v) {
            let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("forward.scene"),
                layout: &self.scene_layout,
                entries: &[
                    buffer_entry(0, &scene.instances.buffer),
                    buffer_entry(3, &scene.materials.buffer),
                    buffer_entry(4, &scene.lights.buffer),
                    buffer_entry(5, &counters.buffer),
                ],
            });
            self.scene_group = Some((v, group));
        }
        if self.material_groups.as_ref().map(|g| g.0) != Some(v) {
            let groups = material_groups(device, &self.material_layout, &self.sampler, scene);
            self.material_groups = Some((v, groups));
        }
    }

    /// Clears depth and the HDR target (to the background, black for the heat map) and
    /// shades the scene's draws into it with depth test Greater and depth write.
    #[allow(clippy::too_many_arguments)]
    pub fn run(
        &mut self,
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        view_group: &wgpu::BindGroup,
        scene: &SceneGpu,
        targets: &FrameTargets,
        counters: &LightCounters,
        flags: &'static [&'static str],
        timestamps: Option<wgpu::RenderPassTimestampWrites<'_>>,
    ) {
        self.prepare(device, scene, counters);
        let layouts = [&self.view_layout, &self.scene_layout, &self.material_layout];
        let pipelines = self.pipelines.get(flags, |f| {
            instance_pipelines(
                device,
                &ShaderVariant::new(PATH, f),
                &layouts,
                Some(("fs", &[Some(HDR_FORMAT.into())])),
                depth_state(wgpu::CompareFunction::Greater, true),
            )
        });
        let clear = clear_color(flags);
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("forward"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &targets.hdr.view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(clear),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(super::cleared_depth(&targets.depth.view)),
            timestamp_writes: timestamps,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_bind_group(0, view_group, &[]);
        pass.set_bind_group(1, &self.scene_group.as_ref().expect("prepared").1, &[]);
        let groups = &self.material_groups.as_ref().expect("prepared").1;
        draw_instances(&mut pass, scene, &scene.draws, pipelines, groups);
    }
}
