//! Deferred lighting, naive: every pixel loops over every light.

use super::{ShadePipelines, deferred_bindings, deferred_entries};
use crate::frame::LightingMethod;
use crate::render::graph::BindGroupCache;
use crate::render::graph::PassDecl;
use crate::render::graph::pass::{FramePlan, Pass, PassContext};

pub const PATH: &str = "lighting/deferred.wgsl";

#[derive(Debug)]
pub struct LightingPass {
    layout: wgpu::BindGroupLayout,
    view_layout: wgpu::BindGroupLayout,
    pipelines: ShadePipelines,
    /// By the scene's bindings and the targets.
    group: BindGroupCache<(u64, u64)>,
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
            group: BindGroupCache::default(),
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn run(&mut self, cx: &mut PassContext<'_>) {
        let target = cx.shade_target();
        let timestamps = cx.timer.pass_writes("lighting");
        let layout = &self.layout;
        let group = self
            .group
            .get((cx.scene.bindings_version, cx.targets.id), || {
                cx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("lighting"),
                    layout,
                    entries: &deferred_bindings(cx.targets, cx.scene, cx.counters),
                })
            });
        self.pipelines.draw(
            cx.device,
            cx.encoder,
            "lighting",
            PATH,
            cx.plan.flags,
            &[&self.view_layout, &self.layout],
            [cx.view_group, group],
            cx.targets,
            target,
            false,
            timestamps,
        );
    }
}

impl Pass for LightingPass {
    fn name(&self) -> &'static str {
        "lighting"
    }

    fn declare(&self, plan: &FramePlan<'_>) -> PassDecl {
        plan.deferred_reads()
            .writes([plan.shaded()])
            .skip_if(plan.method_skip(LightingMethod::DeferredNaive))
    }

    fn record(&mut self, cx: &mut PassContext<'_>) {
        self.run(cx);
    }
}
