//! Deferred lighting: reads the G-buffer and the material table, loops over every
//! light per pixel, writes HDR radiance.

use super::{fullscreen_pipeline, gbuffer_read_entries, storage_entry};
use crate::render::scene_gpu::SceneGpu;
use crate::render::shader_lib::ShaderVariant;
use crate::render::targets::{FrameTargets, HDR_FORMAT};

pub const VARIANT: ShaderVariant = ShaderVariant::new("lighting/deferred.wgsl", &[]);

#[derive(Debug)]
pub struct LightingPass {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    group: Option<((u64, u64), wgpu::BindGroup)>,
}

impl LightingPass {
    pub fn new(device: &wgpu::Device, view_layout: &wgpu::BindGroupLayout) -> LightingPass {
        let [a, n, d] = gbuffer_read_entries();
        let fs = wgpu::ShaderStages::FRAGMENT;
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("lighting"),
            entries: &[a, n, d, storage_entry(3, fs), storage_entry(4, fs)],
        });
        let pipeline = fullscreen_pipeline(device, &VARIANT, &[view_layout, &layout], HDR_FORMAT);
        LightingPass {
            pipeline,
            layout,
            group: None,
        }
    }

    /// `targets_version` changes whenever the frame targets are recreated.
    pub fn run(
        &mut self,
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        view_group: &wgpu::BindGroup,
        scene: &SceneGpu,
        targets: &FrameTargets,
        targets_version: u64,
        timestamps: Option<wgpu::RenderPassTimestampWrites<'_>>,
    ) {
        let key = (scene.bindings_version, targets_version);
        if self.group.as_ref().map(|g| g.0) != Some(key) {
            let tv = wgpu::BindingResource::TextureView;
            let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("lighting"),
                layout: &self.layout,
                entries: &[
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
                        resource: scene.materials.buffer.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 4,
                        resource: scene.lights.buffer.as_entire_binding(),
                    },
                ],
            });
            self.group = Some((key, group));
        }
        super::draw_fullscreen(
            encoder,
            "lighting",
            &self.pipeline,
            view_group,
            &self.group.as_ref().expect("just built").1,
            &targets.hdr.view,
            timestamps,
        );
    }
}
