//! The f32 accumulation target of the additive methods (deferred-volumes,
//! forward-multipass) and the resolve pass that rounds it once into the f16 HDR target.
//!
//! Summing thousands of overlapping lights by blending into f16 rounds at every add,
//! where the single-pass methods sum in f32 and round once; so where the adapter can
//! blend `Rgba32Float`, the additive passes draw into this target instead.

use super::{draw_fullscreen, fullscreen_pipeline, texture_entry};
use crate::render::shader_lib::ShaderVariant;
use crate::render::targets::{FrameTargets, HDR_FORMAT, Target};

pub const RESOLVE: ShaderVariant = ShaderVariant::new("lighting/volumes_resolve.wgsl", &[]);
pub const ACCUMULATION_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba32Float;

#[derive(Debug)]
pub struct Accumulation {
    label: &'static str,
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    /// For the frame targets of this version: the target and the resolve's bind group.
    target: Option<(u64, Target, wgpu::BindGroup)>,
}

impl Accumulation {
    /// `None` where the adapter cannot blend `Rgba32Float`.
    pub fn new(
        device: &wgpu::Device,
        view_layout: &wgpu::BindGroupLayout,
        float32_blendable: bool,
        label: &'static str,
    ) -> Option<Accumulation> {
        float32_blendable.then(|| {
            let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(label),
                entries: &[texture_entry(
                    0,
                    wgpu::TextureSampleType::Float { filterable: false },
                )],
            });
            Accumulation {
                label,
                pipeline: fullscreen_pipeline(
                    device,
                    &RESOLVE,
                    &[view_layout, &layout],
                    HDR_FORMAT,
                ),
                layout,
                target: None,
            }
        })
    }

    /// The accumulation target for `targets` (recreated when they change).
    pub fn view(
        &mut self,
        device: &wgpu::Device,
        targets: &FrameTargets,
        targets_version: u64,
    ) -> &wgpu::TextureView {
        if self.target.as_ref().map(|t| t.0) != Some(targets_version) {
            let t = Target::new(
                device,
                self.label,
                ACCUMULATION_FORMAT,
                targets.width,
                targets.height,
                wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            );
            let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(self.label),
                layout: &self.layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(&t.view),
                }],
            });
            self.target = Some((targets_version, t, group));
        }
        &self.target.as_ref().expect("just built").1.view
    }

    /// Rounds the accumulated sum into `hdr`; call after [`view`](Self::view).
    pub fn resolve(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        label: &str,
        view_group: &wgpu::BindGroup,
        hdr: &wgpu::TextureView,
        timestamps: Option<wgpu::RenderPassTimestampWrites<'_>>,
    ) {
        let group = &self.target.as_ref().expect("view() first").2;
        draw_fullscreen(
            encoder,
            label,
            &self.pipeline,
            view_group,
            group,
            hdr,
            timestamps,
        );
    }
}
