//! Shows a G-buffer channel (albedo, normal, depth, material ID) on the output.

use super::{display_pipeline, gbuffer_read_entries};
use crate::render::shader_lib::ShaderVariant;
use crate::render::targets::FrameTargets;

pub const VARIANT: ShaderVariant = ShaderVariant::new("debug/debug_view.wgsl", &[]);

#[derive(Debug)]
pub struct DebugViewPass {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    group: Option<(u64, wgpu::BindGroup)>,
}

impl DebugViewPass {
    pub fn new(
        device: &wgpu::Device,
        view_layout: &wgpu::BindGroupLayout,
        output: wgpu::TextureFormat,
    ) -> DebugViewPass {
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("debug_view"),
            entries: &gbuffer_read_entries(),
        });
        let pipeline = display_pipeline(device, &VARIANT, &[view_layout, &layout], output);
        DebugViewPass {
            pipeline,
            layout,
            group: None,
        }
    }

    pub fn run(
        &mut self,
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        view_group: &wgpu::BindGroup,
        targets: &FrameTargets,
        targets_version: u64,
        output: &wgpu::TextureView,
        timestamps: Option<wgpu::RenderPassTimestampWrites<'_>>,
    ) {
        if self.group.as_ref().map(|g| g.0) != Some(targets_version) {
            let tv = wgpu::BindingResource::TextureView;
            let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("debug_view"),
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
                ],
            });
            self.group = Some((targets_version, group));
        }
        super::draw_fullscreen(
            encoder,
            "debug_view",
            &self.pipeline,
            view_group,
            &self.group.as_ref().expect("just built").1,
            output,
            timestamps,
        );
    }
}
