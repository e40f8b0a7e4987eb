//! Post-process anti-aliasing of the display image ([`crate::frame::AntiAliasing`]):
//! FXAA in one pass, MLAA and SMAA 1x in three (edges, blend weights, blend). It reads
//! the display image the tonemap pass (or a fused lighting pass) wrote and writes the
//! next one, so a game's passes after tonemapping see the anti-aliased image. SMAA's
//! area and search textures are generated once ([`crate::render::smaa_tables`]) and kept
//! here; with [`AaEdges::Depth`] the edge pass reads the depth buffer instead of luma.

use crate::frame::{AaEdges, AntiAliasing};
use crate::render::graph::pass::{FramePlan, Pass, PassContext};
use crate::render::graph::{PassDecl, Resource};
use crate::render::shader_lib::ShaderVariant;
use crate::render::smaa_tables;
use crate::render::targets::Target;
use crate::render::timing::GpuTimer;
use wgpu::util::DeviceExt;

pub const FXAA: ShaderVariant = ShaderVariant::new("post/fxaa.wgsl", &[]);
pub const MLAA: ShaderVariant = ShaderVariant::new("post/mlaa.wgsl", &[]);
pub const SMAA: ShaderVariant = ShaderVariant::new("post/mlaa.wgsl", &["SMAA", "AREA_TEX"]);
pub const SMAA_ANALYTIC: ShaderVariant = ShaderVariant::new("post/mlaa.wgsl", &["SMAA"]);
pub const MLAA_DEPTH: ShaderVariant = ShaderVariant::new("post/mlaa.wgsl", &["DEPTH_EDGES"]);
pub const SMAA_DEPTH: ShaderVariant =
    ShaderVariant::new("post/mlaa.wgsl", &["SMAA", "AREA_TEX", "DEPTH_EDGES"]);
pub const SMAA_ANALYTIC_DEPTH: ShaderVariant =
    ShaderVariant::new("post/mlaa.wgsl", &["SMAA", "DEPTH_EDGES"]);

/// The edges (left, top) and the blend weights between MLAA's passes.
const EDGES_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rg8Unorm;
const WEIGHTS_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// Every variant the pass can build, for the shader validation test.
pub fn variants() -> [ShaderVariant; 7] {
    [
        FXAA,
        MLAA,
        SMAA,
        SMAA_ANALYTIC,
        MLAA_DEPTH,
        SMAA_DEPTH,
        SMAA_ANALYTIC_DEPTH,
    ]
}

/// The variant of a three-pass mode with its edge detection.
fn morphological_variant(mode: AntiAliasing, edges: AaEdges) -> ShaderVariant {
    let depth = edges == AaEdges::Depth;
    match (mode, depth) {
        (AntiAliasing::Smaa, false) => SMAA,
        (AntiAliasing::Smaa, true) => SMAA_DEPTH,
        (AntiAliasing::SmaaAnalytic, false) => SMAA_ANALYTIC,
        (AntiAliasing::SmaaAnalytic, true) => SMAA_ANALYTIC_DEPTH,
        (_, false) => MLAA,
        (_, true) => MLAA_DEPTH,
    }
}

/// SMAA's area and search textures, uploaded once.
#[derive(Debug)]
struct Tables {
    area: wgpu::TextureView,
    search: wgpu::TextureView,
}

impl Tables {
    fn new(device: &wgpu::Device, queue: &wgpu::Queue) -> Tables {
        let upload = |label, side, data: &[u8]| {
            device
                .create_texture_with_data(
                    queue,
                    &wgpu::TextureDescriptor {
                        label: Some(label),
                        size: wgpu::Extent3d {
                            width: side,
                            height: side,
                            depth_or_array_layers: 1,
                        },
                        mip_level_count: 1,
                        sample_count: 1,
                        dimension: wgpu::TextureDimension::D2,
                        format: wgpu::TextureFormat::Rg8Unorm,
                        usage: wgpu::TextureUsages::TEXTURE_BINDING,
                        view_formats: &[],
                    },
                    wgpu::util::TextureDataOrder::LayerMajor,
                    data,
                )
                .create_view(&Default::default())
        };
        Tables {
            area: upload(
                "smaa area",
                smaa_tables::AREA_SIZE,
                &smaa_tables::area_texture(),
            ),
            search: upload(
                "smaa search",
                smaa_tables::SEARCH_SIZE,
                &smaa_tables::search_texture(),
            ),
        }
    }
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
    /// Display image, bilinear sampler and its encoded view (FXAA); two textures (MLAA's passes); the
    /// edges, sampler and SMAA's tables (SMAA's weights); the depth (depth edges).
    fxaa_layout: wgpu::BindGroupLayout,
    pair_layout: wgpu::BindGroupLayout,
    tables_layout: wgpu::BindGroupLayout,
    depth_layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    /// Built on first use: a game that never anti-aliases compiles none of them.
    /// FXAA's full-screen pass, and its mark and stencil-tested passes.
    fxaa: Option<wgpu::RenderPipeline>,
    fxaa_marked: Option<(wgpu::RenderPipeline, wgpu::RenderPipeline)>,
    morphological: Vec<((AntiAliasing, AaEdges), Morphological)>,
    tables: Option<Tables>,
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
                texture(2),
            ],
        });
        let pair_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("mlaa"),
            entries: &[texture(0), texture(1)],
        });
        let tables_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("smaa weights"),
            entries: &[
                texture(0),
                texture(1),
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
                texture(3),
                texture(4),
            ],
        });
        let depth_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("aa depth edges"),
            entries: &[super::texture_entry(5, wgpu::TextureSampleType::Depth)],
        });
        // Clamped at the border (the default address mode), linear: MLAA's bilinear
        // edge fetches and FXAA.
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
            tables_layout,
            depth_layout,
            sampler,
            fxaa: None,
            fxaa_marked: None,
            morphological: Vec::new(),
            tables: None,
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
        // Sampling an sRGB-format display image returns linear values, except through
        // the encoded view the luma edges read.
        let encoded = self.reads_encoded() && (entry == "fs_edges" || variant == &FXAA);
        let decodes = self.output.is_srgb() && !encoded;
        let linear = ("DISPLAY_LINEAR", if decodes { 1.0 } else { 0.0 });

        let distances = ("AREA_DISTANCES", smaa_tables::AREA_DISTANCES as f64);
        let constants: &[(&str, f64)] = if variant.flags.contains(&"AREA_TEX") {
            &[linear, distances]
        } else {
            &[linear]
        };
        super::fullscreen_pipeline_with(
            device,
            variant,
            layouts,
            format,
            entry,
            depth_stencil,
            constants,
        )
    }

    /// Luma edges and FXAA read an sRGB display image through a view without the
    /// decode: the encoded bytes are the perceptual values the edge thresholds want (and
    /// what FXAA 3.11 filters), and on lavapipe decoding seven texels a pixel was half
    /// the SMAA edge pass's time.
    fn reads_encoded(&self) -> bool {
        self.output.is_srgb()
    }

    /// `input` without the sRGB decode.
    fn encoded_view(&self, input: &wgpu::TextureView) -> wgpu::TextureView {
        input.texture().create_view(&wgpu::TextureViewDescriptor {
            label: Some("display (encoded)"),
            format: Some(self.output.remove_srgb_suffix()),
            ..Default::default()
        })
    }

    fn morphological(
        &self,
        device: &wgpu::Device,
        view_layout: &wgpu::BindGroupLayout,
        variant: &ShaderVariant,
    ) -> Morphological {
        use super::shadow_stencil::{face, stencil_equal, stencil_state};
        let layouts = [view_layout, &self.pair_layout];
        let depth = variant.flags.contains(&"DEPTH_EDGES");
        let edge_layouts = [view_layout, &self.depth_layout];
        let tables = variant.flags.contains(&"AREA_TEX");
        let weight_layouts = [view_layout, &self.tables_layout];
        let unmarked = stencil_state(
            face(
                wgpu::CompareFunction::NotEqual,
                wgpu::StencilOperation::Keep,
            ),
            0,
        );
        let (v, l) = (variant, &layouts);
        Morphological {
            edges: self.pipeline(
                device,
                v,
                "fs_edges",
                if depth { &edge_layouts } else { l },
                EDGES_FORMAT,
                Some(mark_state()),
            ),
            weights: self.pipeline(
                device,
                v,
                "fs_weights",
                if tables { &weight_layouts } else { l },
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

impl AntiAliasPass {
    /// FXAA on the pixels it changes only: a pass marks them in the stencil (the same
    /// contrast test `fs` returns early on), the image is copied to the output, and
    /// `fs` draws over the marked pixels. On lavapipe, which runs a shader's every
    /// instruction for each pixel whatever it returns early on, the full-screen pass
    /// cost its edge walk everywhere.
    fn fxaa_behind_stencil(
        &mut self,
        cx: &mut PassContext<'_>,
        input: &wgpu::TextureView,
        output: &wgpu::TextureView,
        group: &wgpu::BindGroup,
    ) {
        use super::shadow_stencil::stencil_equal;
        let device = cx.device;
        if self.fxaa_marked.is_none() {
            let layouts = [cx.view_layout, &self.fxaa_layout];
            let mark = Some(mark_state());
            self.fxaa_marked = Some((
                self.pipeline(device, &FXAA, "fs_mark", &layouts, EDGES_FORMAT, mark),
                self.pipeline(
                    device,
                    &FXAA,
                    "fs",
                    &layouts,
                    self.output,
                    Some(stencil_equal()),
                ),
            ));
        }
        let size = (cx.plan.frame.view.width, cx.plan.frame.view.height);
        self.intermediate(device, size);
        let t = self.intermediate.as_ref().expect("made above");
        let (mark, filter) = self.fxaa_marked.as_ref().expect("built above");
        // One timing from before the copy to the filter's end.
        let mut end = timed_copy(cx.timer, cx.encoder, "antialias", input, output);
        let steps = [
            ("fxaa mark", mark, &t.edges.view, wgpu::LoadOp::Clear(0)),
            ("fxaa", filter, output, wgpu::LoadOp::Load),
        ];
        for (label, pipeline, target, stencil_load) in steps {
            let timestamps = if label == "fxaa" { end.take() } else { None };
            let stencil = wgpu::Operations {
                load: stencil_load,
                store: wgpu::StoreOp::Store,
            };
            let stencil = Some((&t.stencil.view, Some(stencil)));
            let mut pass = super::begin_color_pass(
                cx.encoder,
                label,
                target,
                wgpu::LoadOp::Load,
                stencil,
                timestamps,
            );
            super::draw_fullscreen_with(&mut pass, pipeline, [cx.view_group, group], Some(1));
        }
    }
}

/// Why the pass does not run this frame, if it does not.
pub fn skip(plan: &FramePlan<'_>) -> Option<String> {
    plan.lit_skip().or_else(|| {
        (plan.anti_aliasing() == AntiAliasing::Off).then(|| {
            if plan.frame.view.settings.anti_aliasing == AntiAliasing::Auto {
                plan.auto_off_reason(
                    "anti-aliasing",
                    "SMAA's three passes cost 12-17 % of a 720p frame",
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
            AntiAliasing::Mlaa | AntiAliasing::Smaa | AntiAliasing::SmaaAnalytic => {
                let decl = if plan.frame.view.settings.aa_edges == AaEdges::Depth {
                    decl.reads([Resource::DEPTH])
                } else {
                    decl
                };
                decl.subpass("aa_edges")
                    .subpass("aa_weights")
                    .subpass("aa_blend")
            }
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
            let encoded = self.reads_encoded().then(|| self.encoded_view(input));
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
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: wgpu::BindingResource::TextureView(
                            encoded.as_ref().unwrap_or(input),
                        ),
                    },
                ],
            });
            if copyable(input.texture(), output.texture()) {
                self.fxaa_behind_stencil(cx, input, output, &group);
                return;
            }
            let pipeline = self.fxaa.as_ref().expect("built above");
            let timestamps = cx.timer.pass_writes("antialias");
            let mut pass = super::begin_overwrite(cx.encoder, "fxaa", output, None, timestamps);
            super::draw_fullscreen_with(&mut pass, pipeline, [cx.view_group, &group], None);
            return;
        }
        let edges = cx.plan.frame.view.settings.aa_edges;
        let key = (mode, edges);
        let variant = morphological_variant(mode, edges);
        if !self.morphological.iter().any(|(k, _)| *k == key) {
            let built = self.morphological(device, cx.view_layout, &variant);
            self.morphological.push((key, built));
        }
        let tables = variant.flags.contains(&"AREA_TEX");
        if tables && self.tables.is_none() {
            self.tables = Some(Tables::new(device, cx.queue));
        }
        let depth = match edges {
            AaEdges::Depth => match cx.read(Resource::DEPTH) {
                Some(d) => Some(d),
                None => return,
            },
            AaEdges::Luma => None,
        };
        let size = (cx.plan.frame.view.width, cx.plan.frame.view.height);
        self.intermediate(device, size);
        let t = self.intermediate.as_ref().expect("made above");
        let p = &self
            .morphological
            .iter()
            .find(|(k, _)| *k == key)
            .expect("built above")
            .1;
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
        let edge_group = match depth {
            Some(depth) => device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("aa depth edges"),
                layout: &self.depth_layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 5,
                    resource: wgpu::BindingResource::TextureView(depth),
                }],
            }),
            None if self.reads_encoded() => {
                let encoded = self.encoded_view(input);
                pair("aa edges", &encoded, &encoded)
            }
            None => pair("aa edges", input, input),
        };
        let weight_group = match (&self.tables, tables) {
            (Some(tables), true) => {
                let view = |binding, view| wgpu::BindGroupEntry {
                    binding,
                    resource: wgpu::BindingResource::TextureView(view),
                };
                device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("smaa weights"),
                    layout: &self.tables_layout,
                    entries: &[
                        view(0, &t.edges.view),
                        view(1, input),
                        wgpu::BindGroupEntry {
                            binding: 2,
                            resource: wgpu::BindingResource::Sampler(&self.sampler),
                        },
                        view(3, &tables.area),
                        view(4, &tables.search),
                    ],
                })
            }
            _ => pair("aa weights", &t.edges.view, input),
        };
        let steps = [
            ("aa_edges", &p.edges, edge_group, &t.edges.view),
            ("aa_weights", &p.weights, weight_group, &t.weights.view),
            (
                "aa_blend",
                &p.blend,
                pair("aa blend", &t.weights.view, input),
                output,
            ),
        ];
        // Edges clear and mark the stencil; weights and the blend test it (the unmarked
        // pixels reach the output by a copy, not by the blend's five loads). On lavapipe
        // this took the blend from as long as the edges to a fraction.
        let stencil_ops = [
            Some(wgpu::Operations {
                load: wgpu::LoadOp::Clear(0),
                store: wgpu::StoreOp::Store,
            }),
            None,
            None,
        ];
        // Where both textures allow it, the unmarked pixels reach the output by a texture
        // copy ahead of the blend pass (a memory copy, where the copy draw is a load and
        // a store per pixel), and the blend draws over it.
        let copied = copyable(input.texture(), output.texture());
        for ((label, pipeline, group, target), ops) in steps.iter().zip(stencil_ops) {
            let blend = *label == "aa_blend";
            let (timestamps, load) = if blend && copied {
                // Timed from before the copy to the blend pass's end.
                let end = timed_copy(cx.timer, cx.encoder, label, input, output);
                (end, wgpu::LoadOp::Load)
            } else {
                let clear = wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT);
                (cx.timer.pass_writes(label), clear)
            };
            let stencil = Some((&t.stencil.view, ops));
            let mut pass =
                super::begin_color_pass(cx.encoder, label, target, load, stencil, timestamps);
            if blend && !copied {
                super::draw_fullscreen_with(&mut pass, &p.copy, [cx.view_group, group], Some(1));
            }
            super::draw_fullscreen_with(&mut pass, pipeline, [cx.view_group, group], Some(1));
        }
    }
}

/// The stencil state of the passes that mark the pixels the later passes run on.
fn mark_state() -> wgpu::DepthStencilState {
    use super::shadow_stencil::{face, stencil_state};
    let always = face(
        wgpu::CompareFunction::Always,
        wgpu::StencilOperation::Replace,
    );
    stencil_state(always, 0xff)
}

/// Starts timing `label` and copies `input` to `output` (the pixels the stencilled
/// passes after it leave alone); the writes returned end the timing with a pass.
fn timed_copy<'t>(
    timer: &'t mut GpuTimer,
    encoder: &mut wgpu::CommandEncoder,
    label: &'static str,
    input: &wgpu::TextureView,
    output: &wgpu::TextureView,
) -> Option<wgpu::RenderPassTimestampWrites<'t>> {
    let slot = timer.span_slot(label);
    if let Some((set, slot)) = slot {
        encoder.write_timestamp(set, 2 * slot);
    }
    encoder.copy_texture_to_texture(
        input.texture().as_image_copy(),
        output.texture().as_image_copy(),
        input.texture().size(),
    );
    slot.map(|(set, slot)| wgpu::RenderPassTimestampWrites {
        query_set: set,
        beginning_of_pass_write_index: None,
        end_of_pass_write_index: Some(2 * slot + 1),
    })
}

/// Whether the blend's untouched pixels can be copied from `from` to `to`.
fn copyable(from: &wgpu::Texture, to: &wgpu::Texture) -> bool {
    from.usage().contains(wgpu::TextureUsages::COPY_SRC)
        && to.usage().contains(wgpu::TextureUsages::COPY_DST)
        && from.format() == to.format()
        && from.size() == to.size()
}
