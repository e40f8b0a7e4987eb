//! Exposure and the view's tonemap ([`crate::frame::Tonemap`]) from the HDR target to
//! the output. Under auto exposure it reads the multiplier the auto-exposure pass
//! copied into the view uniform.

use super::{display_pipeline, texture_entry};
use crate::frame::{DebugView, LightingMethod};
use crate::render::graph::pass::{FramePlan, Pass, PassContext};
use crate::render::graph::{BindGroupCache, PassDecl, Resource};
use crate::render::shader_lib::ShaderVariant;

pub const VARIANT: ShaderVariant = ShaderVariant::new("tonemap/tonemap.wgsl", &[]);
/// The heat map from summed light counts in the HDR target's red channel.
pub const COUNTS_VARIANT: ShaderVariant =
    ShaderVariant::new("tonemap/tonemap.wgsl", &["HEAT_COUNTS"]);

#[derive(Debug)]
pub struct TonemapPass {
    /// Plain, and colouring summed light counts.
    pipelines: [wgpu::RenderPipeline; 2],
    layout: wgpu::BindGroupLayout,
    /// By the HDR target's id.
    group: BindGroupCache<u64>,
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
            group: BindGroupCache::default(),
        }
    }
}

impl Pass for TonemapPass {
    fn name(&self) -> &'static str {
        "tonemap"
    }

    fn declare(&self, plan: &FramePlan<'_>) -> PassDecl {
        PassDecl::new()
            .reads([Resource::HDR])
            .reads(
                super::auto_exposure::skip(plan)
                    .is_none()
                    .then_some(Resource::EXPOSURE),
            )
            .writes([Resource::DISPLAY])
            .skip_if(plan.lit_skip())
            .skip_if(plan.fused.then(|| {
                "the lighting pass tonemaps into the output: nothing reads the HDR target \
                 (Renderer::set_keep_hdr)"
                    .to_string()
            }))
    }

    fn record(&mut self, cx: &mut PassContext<'_>) {
        // Volumes and multipass sum evaluated-light counts under the heat map; the
        // tonemap pass colours the sum.
        let counts = matches!(
            cx.plan.method,
            LightingMethod::DeferredVolumes | LightingMethod::ForwardMultipass
        ) && cx.plan.debug_view() == DebugView::LightHeatmap;
        let hdr = &cx.targets.hdr();
        let (device, layout) = (cx.device, &self.layout);
        let group = self.group.get(hdr.id, || {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("tonemap"),
                layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(&hdr.view),
                }],
            })
        });
        let (output, _) = cx.display.expect("the graph binds the display image");
        super::draw_fullscreen(
            cx.encoder,
            "tonemap",
            &self.pipelines[counts as usize],
            cx.view_group,
            group,
            output,
            cx.timer.pass_writes("tonemap"),
        );
    }
}
