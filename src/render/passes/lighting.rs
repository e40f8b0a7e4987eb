//! Deferred lighting, naive: every pixel loops over every light.

use super::{ShadePipelines, ShadeTarget, deferred_bindings, deferred_entries};
use crate::render::counters::LightCounters;
use crate::render::scene_gpu::SceneGpu;
use crate::render::targets::FrameTargets;

pub const PATH: &str = "lighting/deferred.wgsl";

#[derive(Debug)]
pub struct LightingPass {
    layout: wgpu::BindGroupLayout,
    view_layout: wgpu::BindGroupLayout,
    pipelines: ShadePipelines,
    group: Option<((u64, u64), wgpu::BindGroup)>,
}

impl LightingPass {
    pub fn new(device: &wgpu::Device, view_layout: &wgpu::BindGroupLayout) -> LightingPass {
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("lighting"),
            entries: &deferred_entries(wgpu::ShaderStages::FRAGMENT),
        });
        LightingPass {
            layout,
            view_layout: view_layout.clone(),
            pipelines: ShadePipelines::default(),
            group: None,
        }
    }

    /// `targets_version` changes whenever the frame targets are recreated.
    #[allow(clippy::too_many_arguments)]
    pub fn run(
        &mut self,
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        view_group: &wgpu::BindGroup,
        scene: &SceneGpu,
        targets: &FrameTargets,
        targets_version: u64,
        counters: &LightCounters,
        flags: &'static [&'static str],
        target: ShadeTarget<'_>,
        timestamps: Option<wgpu::RenderPassTimestampWrites<'_>>,
    ) {
        let key = (scene.bindings_version, targets_version);
        if self.group.as_ref().map(|g| g.0) != Some(key) {
            let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("lighting"),
                layout: &self.layout,
                entries: &deferred_bindings(targets, scene, counters),
            });
            self.group = Some((key, group));
        }
        self.pipelines.draw(
            device,
            encoder,
            "lighting",
            PATH,
            flags,
            &[&self.view_layout, &self.layout],
            [view_group, &self.group.as_ref().expect("just built").1],
            targets,
            target,
            false,
            timestamps,
        );
    }
}
