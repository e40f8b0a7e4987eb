//! Exposure and filmic tonemapping from the HDR target to the output.

use super::{display_pipeline, texture_entry};
use crate::render::shader_lib::ShaderVariant;
use crate::render::targets::FrameTargets;

pub const VARIANT: ShaderVariant = ShaderVariant::new("tonemap/tonemap.wgsl", &[]);
/// The heat map from summed light counts in the HDR target's red channel.
pub const COUNTS_VARIANT: ShaderVariant =
    ShaderVariant::new("tonemap/tonemap.wgsl", &["HEAT_COUNTS"]);

#[derive(Debug)]
pub struct TonemapPass {
    /// Plain, and colouring summed light counts.
    pipelines: [wgpu::RenderPipeline; 2],
    layout: wgpu::BindGroupLayout,
    group: Option<(u64, wgpu::BindGroup)>,
}

impl TonemapPass {
    pub fn new(
        device: &wgpu::Device,
        view_layout: &wgpu::BindGroupLayout,
        output: wgpu::TextureFormat,
    ) -> TonemapPass {
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("tonemap"),
            entries: &[texture_entry(
                0,
                wgpu::TextureSampleType::Float { filterable: false },
            )],
        });
        let pipelines = [&VARIANT, &COUNTS_VARIANT]
            .map(|v| display_pipeline(device, v, &[view_layout, &layout], output));
        TonemapPass {
            pipelines,
            layout,
            group: None,
        }
    }

    #[allow(clippy::too_many_arguments)]
    pub fn run(
        &mut self,
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        view_group: &wgpu::BindGroup,
        targets: &FrameTargets,
        targets_version: u64,
        output: &wgpu::TextureView,
        counts: bool,
        timestamps: Option<wgpu::RenderPassTimestampWrites<'_>>,
    ) {
        if self.group.as_ref().map(|g| g.0) != Some(targets_version) {
            let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("tonemap"),
                layout: &self.layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(&targets.hdr.view),
                }],
            });
            self.group = Some((targets_version, group));
        }
        super::draw_fullscreen(
            encoder,
            "tonemap",
            &self.pipelines[counts as usize],
            view_group,
            &self.group.as_ref().expect("just built").1,
            output,
            timestamps,
        );
    }
}
