//! Screen-space ambient occlusion ([`crate::frame::AmbientOcclusion`]): a GTAO horizon
//! search at half resolution from the G-buffer's full-resolution depth and normal
//! (`shaders/ssao/gtao.wgsl`), a bilateral (tangent-plane distance) denoise at half
//! resolution (`denoise.wgsl`), and a depth-aware upsample (`upsample.wgsl`) into the
//! AO target, which the deferred lighting multiplies into the occlusion of the ambient
//! and baked light only.

use crate::frame::{AmbientOcclusion, AoMode, DebugView, FrameData};
use crate::render::graph::pass::{FramePlan, Pass, PassContext};
use crate::render::graph::{BindGroupCache, PassDecl, Resource};
use crate::render::shader_lib::ShaderVariant;
use crate::render::targets::Target;
use bytemuck::{Pod, Zeroable};

pub const GTAO: ShaderVariant = ShaderVariant::new("ssao/gtao.wgsl", &[]);
pub const DENOISE: ShaderVariant = ShaderVariant::new("ssao/denoise.wgsl", &[]);
pub const UPSAMPLE: ShaderVariant = ShaderVariant::new("ssao/upsample.wgsl", &[]);

/// The AO image the lighting reads: visibility in [0, 1].
pub const AO_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R8Unorm;
/// The half-resolution images: visibility and the depth of the pixel each texel
/// stands for.
const HALF_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rg32Float;

/// The fraction of the radius over which a sample's occlusion fades out (ending at R).
/// Short: the reference's cutoff is hard, and a 10 % fade lightened the Cornell box's
/// corners by 0.015 MAE.
const FALLOFF: f32 = 0.02;

/// Every variant the pass builds, for the shader validation test.
pub fn variants() -> [ShaderVariant; 3] {
    [GTAO, DENOISE, UPSAMPLE]
}

/// Mirrors `AoParams` in `shaders/common/ao_inputs.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
pub struct AoParams {
    pub radius: f32,
    pub falloff: f32,
    pub intensity: f32,
    /// This frame's weight against the accumulated history; 1 ignores the history.
    pub history_weight: f32,
    pub slices: u32,
    pub steps: u32,
    /// Frames accumulated before this one: turns the sampling pattern.
    pub frame: u32,
    pub pad0: u32,
}

impl AoParams {
    /// The parameters of a frame with no history.
    pub fn new(ao: &AmbientOcclusion) -> AoParams {
        let (slices, steps) = ao.quality.slices_steps();
        AoParams {
            radius: ao.radius,
            falloff: ao.radius * FALLOFF,
            intensity: ao.intensity,
            history_weight: 1.0,
            slices,
            steps,
            frame: 0,
            pad0: 0,
        }
    }

    /// The parameters of the `frame`-th still frame in a row (0: the first).
    pub fn accumulating(ao: &AmbientOcclusion, frame: u32) -> AoParams {
        AoParams {
            history_weight: 1.0 / (frame.min(MAX_HISTORY) + 1) as f32,
            frame,
            ..AoParams::new(ao)
        }
    }
}

/// The history's weight stops growing after this many frames (a running average over
/// the last ~16 frames from then on), so a change the still test misses fades out.
pub const MAX_HISTORY: u32 = 15;

/// What must be unchanged for a frame to reuse the last one's AO: the camera, the
/// geometry, the settings and the size.
#[derive(Clone, Copy, Debug, PartialEq)]
struct StillKey {
    clip_from_world: [f32; 16],
    instances_generation: u64,
    params: AoParams,
    size: (u32, u32),
}

/// Why the pass does not run this frame, if it does not. The `ao` debug view runs it
/// whenever AO is on; a lit frame needs a deferred method and something to attenuate.
pub fn skip(plan: &FramePlan<'_>) -> Option<String> {
    let frame = plan.frame;
    let ao = &frame.view.settings.ambient_occlusion;
    if plan.ao_mode() == AoMode::Off {
        return Some(if ao.mode == AoMode::Auto {
            plan.auto_off_reason(
                "ambient occlusion",
                "the high preset costs about half of a 720p frame",
            )
        } else {
            "ambient occlusion is off".into()
        });
    }
    if let Err(e) = ao.validated() {
        return Some(e.to_string());
    }
    if plan.debug_view() == DebugView::Ao {
        return None;
    }
    plan.lit_skip().or_else(|| {
        if !plan.method.is_deferred() {
            Some(format!(
                "lighting method {} has no G-buffer normals to occlude from",
                plan.method.name()
            ))
        } else if !has_ambient(frame) {
            Some(
                "nothing for AO to attenuate: no ambient light, no environment and no lightmaps"
                    .into(),
            )
        } else {
            None
        }
    })
}

/// The frame has light AO attenuates: ambient radiance, an environment or lightmaps.
pub fn has_ambient(frame: &FrameData) -> bool {
    frame.lightmaps.is_some()
        || frame.environment.is_some()
        || frame.view.settings.ambient.max_element() > 0.0
}

#[derive(Debug)]
pub struct SsaoPass {
    layout: wgpu::BindGroupLayout,
    gtao: wgpu::RenderPipeline,
    denoise: wgpu::RenderPipeline,
    upsample: wgpu::RenderPipeline,
    params: wgpu::Buffer,
    /// The half-resolution images: the horizon search (accumulated) of this frame and
    /// of the last, alternating, and denoised.
    half: Option<[Target; 3]>,
    /// The three steps' groups, by the targets' id, the search image written and the
    /// half images' id.
    groups: BindGroupCache<(u64, usize, u64), [wgpu::BindGroup; 3]>,
    /// The last frame's still key, the still frames in a row since, and which search
    /// image it wrote.
    last: Option<StillKey>,
    still_frames: u32,
    parity: usize,
}

impl SsaoPass {
    pub fn new(device: &wgpu::Device, view_layout: &wgpu::BindGroupLayout) -> SsaoPass {
        let float = wgpu::TextureSampleType::Float { filterable: false };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("ssao"),
            entries: &[
                super::texture_entry(0, float),
                super::texture_entry(1, wgpu::TextureSampleType::Uint),
                super::uniform_entry(2),
                super::texture_entry(3, float),
            ],
        });
        let layouts = [view_layout, &layout];
        let build = |variant: &ShaderVariant, format, test: super::PixelTest| {
            super::fullscreen_pipeline_with(
                device,
                variant,
                &layouts,
                format,
                "fs",
                test.state(),
                &[],
            )
        };
        use super::PixelTest::{Every, Geometry};
        SsaoPass {
            gtao: build(&GTAO, HALF_FORMAT, Every),
            denoise: build(&DENOISE, HALF_FORMAT, Every),
            upsample: build(&UPSAMPLE, AO_FORMAT, Geometry),
            layout,
            params: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("ssao params"),
                size: size_of::<AoParams>() as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            half: None,
            groups: BindGroupCache::default(),
            last: None,
            still_frames: 0,
            parity: 0,
        }
    }
}

impl Pass for SsaoPass {
    fn name(&self) -> &'static str {
        "ssao"
    }

    fn declare(&self, plan: &FramePlan<'_>) -> PassDecl {
        PassDecl::new()
            .reads([Resource::DEPTH, Resource::NORMAL_MATERIAL])
            .writes([Resource::AO])
            .skip_if(skip(plan))
            .subpass("ssao_gtao")
            .subpass("ssao_denoise")
            .subpass("ssao_upsample")
    }

    fn record(&mut self, cx: &mut PassContext<'_>) {
        let (device, targets) = (cx.device, cx.targets);
        let Some(ao) = &targets.ao else {
            return;
        };
        let frame = cx.plan.frame;
        let settings = &frame.view.settings.ambient_occlusion;
        let size = (targets.width.div_ceil(2), targets.height.div_ceil(2));
        let key = StillKey {
            clip_from_world: frame.view.clip_from_world().to_cols_array(),
            instances_generation: frame.instances_generation,
            params: AoParams::new(settings),
            size,
        };
        self.still_frames = if self.last == Some(key) && self.half.is_some() {
            self.still_frames.saturating_add(1)
        } else {
            0
        };
        self.last = Some(key);
        self.parity ^= 1;
        cx.stats.ambient_occlusion.accumulated_frames = self.still_frames;
        let params = AoParams::accumulating(settings, self.still_frames);
        cx.queue
            .write_buffer(&self.params, 0, bytemuck::bytes_of(&params));
        if self
            .half
            .as_ref()
            .is_none_or(|[t, _, _]| (t.texture.width(), t.texture.height()) != size)
        {
            let make = |label| {
                Target::new(
                    device,
                    label,
                    HALF_FORMAT,
                    size.0,
                    size.1,
                    wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
                )
            };
            self.half = Some([
                make("ssao (search a)"),
                make("ssao (search b)"),
                make("ssao (denoised)"),
            ]);
        }
        let half = self.half.as_ref().expect("made above");
        let (raw, history, denoised) = (&half[self.parity], &half[1 - self.parity], &half[2]);
        let (layout, params) = (&self.layout, &self.params);
        let group = |input: &wgpu::TextureView| {
            let tv = wgpu::BindingResource::TextureView;
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("ssao"),
                layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: tv(&targets.depth.view),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: tv(&targets.normal_material.view),
                    },
                    super::buffer_entry(2, params),
                    wgpu::BindGroupEntry {
                        binding: 3,
                        resource: tv(input),
                    },
                ],
            })
        };
        let groups = self.groups.get((targets.id, self.parity, denoised.id), || {
            [
                group(&history.view),
                group(&raw.view),
                group(&denoised.view),
            ]
        });
        let steps = [
            ("ssao_gtao", &self.gtao, &raw.view, false),
            ("ssao_denoise", &self.denoise, &denoised.view, false),
            ("ssao_upsample", &self.upsample, &ao.view, true),
        ];
        for ((label, pipeline, out, tested), bind) in steps.into_iter().zip(groups) {
            let timestamps = cx.timer.pass_writes(label);
            let mut pass = cx.encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some(label),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: out,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        // the sky, which the upsample's depth test leaves out, is unoccluded
                        load: wgpu::LoadOp::Clear(wgpu::Color::WHITE),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: tested.then(|| wgpu::RenderPassDepthStencilAttachment {
                    view: &targets.depth.view,
                    depth_ops: None,
                    stencil_ops: None,
                }),
                timestamp_writes: timestamps,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            super::draw_fullscreen_with(&mut pass, pipeline, [cx.view_group, bind], None);
        }
    }
}
