//! Shows a G-buffer channel (albedo, normal, depth, material ID) or the ambient
//! occlusion on the output.

use super::{display_pipeline, gbuffer_read_entries};
use crate::render::graph::pass::{FramePlan, Pass, PassContext};
use crate::render::graph::{BindGroupCache, PassDecl, Resource};
use crate::render::shader_lib::ShaderVariant;

pub const VARIANT: ShaderVariant = ShaderVariant::new("debug/debug_view.wgsl", &[]);

#[derive(Debug)]
pub struct DebugViewPass {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    /// By the targets' id.
    group: BindGroupCache<u64>,
}

impl DebugViewPass {
    pub fn new(
        device: &wgpu::Device,
        view_layout: &wgpu::BindGroupLayout,
        output: wgpu::TextureFormat,
    ) -> DebugViewPass {
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("debug_view"),
            entries: &[
                gbuffer_read_entries().as_slice(),
                &[super::texture_entry(
                    3,
                    wgpu::TextureSampleType::Float { filterable: false },
                )],
            ]
            .concat(),
        });
        let pipeline = display_pipeline(device, &VARIANT, &[view_layout, &layout], output);
        DebugViewPass {
            pipeline,
            layout,
            group: BindGroupCache::default(),
        }
    }
}

impl Pass for DebugViewPass {
    fn name(&self) -> &'static str {
        "debug_view"
    }

    fn declare(&self, plan: &FramePlan<'_>) -> PassDecl {
        let debug = plan.debug_view();
        PassDecl::new()
            .reads(Resource::GBUFFER)
            .reads(
                (debug == crate::frame::DebugView::Ao && super::ssao::skip(plan).is_none())
                    .then_some(Resource::AO),
            )
            .writes([Resource::DISPLAY])
            .skip_if(
                plan.lit
                    .then(|| format!("the `{}` view is lit", debug.name())),
            )
    }

    fn record(&mut self, cx: &mut PassContext<'_>) {
        let (device, layout, targets) = (cx.device, &self.layout, cx.targets);
        let group = self.group.get(targets.id, || {
            let tv = wgpu::BindingResource::TextureView;
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("debug_view"),
                layout,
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
                        resource: tv(targets.ao_view()),
                    },
                ],
            })
        });
        let (output, _) = cx.display.expect("the graph binds the display image");
        super::draw_fullscreen(
            cx.encoder,
            "debug_view",
            &self.pipeline,
            cx.view_group,
            group,
            output,
            cx.timer.pass_writes("debug_view"),
        );
    }
}
