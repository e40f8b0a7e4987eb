//! Post-process anti-aliasing of the display image ([`crate::frame::AntiAliasing`]):
//! FXAA in one pass, MLAA and SMAA 1x in three (edges, blend weights, blend). It reads
//! the display image the tonemap pass (or a fused lighting pass) wrote and writes the
//! next one, so a game's passes after tonemapping see the anti-aliased image.

use crate::frame::AntiAliasing;
use crate::render::graph::pass::{FramePlan, Pass, PassContext};
use crate::render::graph::{PassDecl, Resource};
use crate::render::shader_lib::ShaderVariant;
use crate::render::targets::Target;

pub const FXAA: ShaderVariant = ShaderVariant::new("post/fxaa.wgsl", &[]);
pub const MLAA: ShaderVariant = ShaderVariant::new("post/mlaa.wgsl", &[]);
pub const SMAA: ShaderVariant = ShaderVariant::new("post/mlaa.wgsl", &["SMAA"]);

/// The edges (left, top) and the blend weights between MLAA's passes.
const EDGES_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rg8Unorm;
const WEIGHTS_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// Every variant the pass can build, for the shader validation test.
pub fn variants() -> [ShaderVariant; 3] {
    [FXAA, MLAA, SMAA]
}

#[derive(Debug)]
struct Morphological {
    edges: wgpu::RenderPipeline,
    weights: wgpu::RenderPipeline,
    /// Behind the stencil: the marked pixels blend, the others are copied.
    blend: wgpu::RenderPipeline,
    copy: wgpu::RenderPipeline,
}

#[derive(Debug)]
struct Intermediate {
    size: (u32, u32),
    edges: Target,
    weights: Target,
    /// Marks the pixels with an edge on any side: the weights and blend run behind its
    /// early test.
    stencil: Target,
}

#[derive(Debug)]
pub struct AntiAliasPass {
    output: wgpu::TextureFormat,
    /// Display image and bilinear sampler (FXAA); two textures (MLAA's passes).
    fxaa_layout: wgpu::BindGroupLayout,
    pair_layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    /// Built on first use: a game that never anti-aliases compiles none of them.
    fxaa: Option<wgpu::RenderPipeline>,
    mlaa: Option<Morphological>,
    smaa: Option<Morphological>,
    intermediate: Option<Intermediate>,
}

fn texture(binding: u32) -> wgpu::BindGroupLayoutEntry {
    super::texture_entry(binding, wgpu::TextureSampleType::Float { filterable: true })
}

impl AntiAliasPass {
    pub fn new(device: &wgpu::Device, output: wgpu::TextureFormat) -> AntiAliasPass {
        let fxaa_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("fxaa"),
            entries: &[
                texture(0),
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let pair_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("mlaa"),
            entries: &[texture(0), texture(1)],
        });
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("antialias"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        AntiAliasPass {
            output,
            fxaa_layout,
            pair_layout,
            sampler,
            fxaa: None,
            mlaa: None,
            smaa: None,
            intermediate: None,
        }
    }

    fn pipeline(
        &self,
        device: &wgpu::Device,
        variant: &ShaderVariant,
        entry: &str,
        layouts: &[&wgpu::BindGroupLayout],
        format: wgpu::TextureFormat,
        depth_stencil: Option<wgpu::DepthStencilState>,
    ) -> wgpu::RenderPipeline {
        // Sampling an sRGB-format display image returns linear values.
        let constants = [(
            "DISPLAY_LINEAR",
            if self.output.is_srgb() { 1.0 } else { 0.0 },
        )];
        super::fullscreen_pipeline_with(
            device,
            variant,
            layouts,
            format,
            entry,
            depth_stencil,
            &constants,
        )
    }

    fn morphological(
        &self,
        device: &wgpu::Device,
        view_layout: &wgpu::BindGroupLayout,
        variant: &ShaderVariant,
    ) -> Morphological {
        use super::shadow_stencil::{face, stencil_equal, stencil_state};
        let layouts = [view_layout, &self.pair_layout];
        let mark = stencil_state(
            face(
                wgpu::CompareFunction::Always,
                wgpu::StencilOperation::Replace,
            ),
            0xff,
        );
        let unmarked = stencil_state(
            face(
                wgpu::CompareFunction::NotEqual,
                wgpu::StencilOperation::Keep,
            ),
            0,
        );
        let (v, l) = (variant, &layouts);
        Morphological {
            edges: self.pipeline(device, v, "fs_edges", l, EDGES_FORMAT, Some(mark)),
            weights: self.pipeline(
                device,
                v,
                "fs_weights",
                l,
                WEIGHTS_FORMAT,
                Some(stencil_equal()),
            ),
            blend: self.pipeline(device, v, "fs_blend", l, self.output, Some(stencil_equal())),
            copy: self.pipeline(device, v, "fs_copy", l, self.output, Some(unmarked)),
        }
    }

    fn intermediate(&mut self, device: &wgpu::Device, size: (u32, u32)) -> &Intermediate {
        if self.intermediate.as_ref().is_none_or(|t| t.size != size) {
            let usage =
                wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING;
            let make = |label, format| Target::new(device, label, format, size.0, size.1, usage);
            self.intermediate = Some(Intermediate {
                size,
                edges: make("aa edges", EDGES_FORMAT),
                weights: make("aa weights", WEIGHTS_FORMAT),
                stencil: make("aa stencil", super::shadow_stencil::STENCIL_FORMAT),
            });
        }
        self.intermediate.as_ref().expect("made above")
    }
}

/// Why the pass does not run this frame, if it does not.
pub fn skip(plan: &FramePlan<'_>) -> Option<String> {
    plan.lit_skip().or_else(|| {
        (plan.anti_aliasing() == AntiAliasing::Off).then(|| {
            if plan.frame.view.settings.anti_aliasing == AntiAliasing::Auto {
                plan.auto_off_reason(
                    "anti-aliasing",
                    "SMAA's three full-screen passes cost a quarter of a 720p frame",
                )
            } else {
                "anti-aliasing is off".to_string()
            }
        })
    })
}

impl Pass for AntiAliasPass {
    fn name(&self) -> &'static str {
        "antialias"
    }

    fn declare(&self, plan: &FramePlan<'_>) -> PassDecl {
        let decl = PassDecl::new()
            .reads([Resource::DISPLAY])
            .writes([Resource::DISPLAY])
            .skip_if(skip(plan));
        match plan.anti_aliasing() {
            AntiAliasing::Mlaa | AntiAliasing::Smaa => decl
                .subpass("aa_edges")
                .subpass("aa_weights")
                .subpass("aa_blend"),
            _ => decl,
        }
    }

    fn record(&mut self, cx: &mut PassContext<'_>) {
        let mode = cx.plan.anti_aliasing();
        let (Some((output, _)), Some(input)) = (cx.display, cx.display_in) else {
            return;
        };
        let device = cx.device;
        if mode == AntiAliasing::Fxaa {
            if self.fxaa.is_none() {
                let layouts = [cx.view_layout, &self.fxaa_layout];
                self.fxaa = Some(self.pipeline(device, &FXAA, "fs", &layouts, self.output, None));
            }
            let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("fxaa"),
                layout: &self.fxaa_layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::TextureView(input),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::Sampler(&self.sampler),
                    },
                ],
            });
            let pipeline = self.fxaa.as_ref().expect("built above");
            let timestamps = cx.timer.pass_writes("antialias");
            let mut pass = super::begin_overwrite(cx.encoder, "fxaa", output, None, timestamps);
            super::draw_fullscreen_with(&mut pass, pipeline, [cx.view_group, &group], None);
            return;
        }
        let smaa = mode == AntiAliasing::Smaa;
        if (if smaa { &self.smaa } else { &self.mlaa }).is_none() {
            let built =
                self.morphological(device, cx.view_layout, if smaa { &SMAA } else { &MLAA });
            *(if smaa { &mut self.smaa } else { &mut self.mlaa }) = Some(built);
        }
        let size = (cx.plan.frame.view.width, cx.plan.frame.view.height);
        self.intermediate(device, size);
        let t = self.intermediate.as_ref().expect("made above");
        let p = if smaa { &self.smaa } else { &self.mlaa }
            .as_ref()
            .expect("built above");
        let pair = |label, a: &wgpu::TextureView, b: &wgpu::TextureView| {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(label),
                layout: &self.pair_layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::TextureView(a),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::TextureView(b),
                    },
                ],
            })
        };
        let steps = [
            (
                "aa_edges",
                &p.edges,
                pair("aa edges", input, input),
                &t.edges.view,
            ),
            (
                "aa_weights",
                &p.weights,
                pair("aa weights", &t.edges.view, input),
                &t.weights.view,
            ),
            (
                "aa_blend",
                &p.blend,
                pair("aa blend", &t.weights.view, input),
                output,
            ),
        ];
        // Edges clear and mark the stencil; weights and the blend test it (the blend's
        // pass copies the unmarked pixels first: a load and a store, not the blend's
        // five). On lavapipe this took the blend from as long as the edges to a fraction.
        let stencil_ops = [
            Some(wgpu::Operations {
                load: wgpu::LoadOp::Clear(0),
                store: wgpu::StoreOp::Store,
            }),
            None,
            None,
        ];
        for ((label, pipeline, group, target), ops) in steps.iter().zip(stencil_ops) {
            let timestamps = cx.timer.pass_writes(label);
            let mut pass = cx.encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some(label),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: target,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &t.stencil.view,
                    depth_ops: None,
                    stencil_ops: ops,
                }),
                timestamp_writes: timestamps,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            if *label == "aa_blend" {
                super::draw_fullscreen_with(&mut pass, &p.copy, [cx.view_group, group], Some(1));
            }
            super::draw_fullscreen_with(&mut pass, pipeline, [cx.view_group, group], Some(1));
        }
    }
}
