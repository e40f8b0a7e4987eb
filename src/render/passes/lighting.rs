//! Deferred lighting, naive: every pixel loops over every light.

use super::{ShadePipelines, ShadeTarget, deferred_bindings, deferred_entries};
use crate::frame::LightingMethod;
use crate::render::counters::LightCounters;
use crate::render::graph::BindGroupCache;
use crate::render::graph::PassDecl;
use crate::render::graph::pass::{FramePlan, Pass, PassContext};
use crate::render::scene_gpu::SceneGpu;
use crate::render::targets::FrameTargets;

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
    pub fn run(
        &mut self,
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        view_group: &wgpu::BindGroup,
        scene: &SceneGpu,
        targets: &FrameTargets,
        counters: &LightCounters,
        flags: &'static [&'static str],
        target: ShadeTarget<'_>,
        timestamps: Option<wgpu::RenderPassTimestampWrites<'_>>,
    ) {
        let layout = &self.layout;
        let group = self.group.get((scene.bindings_version, targets.id), || {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("lighting"),
                layout,
                entries: &deferred_bindings(targets, scene, counters),
            })
        });
        self.pipelines.draw(
            device,
            encoder,
            "lighting",
            PATH,
            flags,
            &[&self.view_layout, &self.layout],
            [view_group, group],
            targets,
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
        let target = cx.shade_target();
        let ts = cx.timer.pass_writes("lighting");
        self.run(
            cx.device,
            cx.encoder,
            cx.view_group,
            cx.scene,
            cx.targets,
            cx.counters,
            cx.plan.flags,
            target,
            ts,
        );
    }
}
