//! Forward transparency: instances of blended (`alphaMode: BLEND`) materials, left out
//! of the G-buffer, the forward methods and the shadow maps, are shaded after the opaque
//! lighting straight onto the HDR image: depth-tested against the opaque depth, not
//! writing it, premultiplied alpha.
//!
//! - **Lights.** Each fragment loops over its object's CPU light list
//!   ([`FrameData::object_lights`]), as forward-lists does, with shadows: the tile and
//!   cluster lists are built from the opaque depth and would miss the lights between a
//!   pane and the surface behind it. So the shading is the same whichever opaque
//!   method ran.
//! - **Order** ([`Transparency::Sorted`]): whole instances back to front by the distance
//!   from the camera to their bounds' centre (ties by instance index). Where two objects
//!   interpenetrate, or a large one's centre lies nearer than a small one in front of
//!   it, one of them is blended in the wrong order over the overlap; the triangles of one
//!   mesh go in index order. [`Transparency::Oit`] (weighted blended OIT) needs no order
//!   and approximates it everywhere layers overlap.
//! - **Batching.** The frame's transparent draws share one light-list variant (the one
//!   for the longest list among them), so sorting costs no pipeline switch except
//!   between face-culling modes; consecutive instances of one mesh and material are one
//!   instanced draw.
//! - **Shadows.** Blended instances cast none (the reference's shadow rays pass them).

use super::forward::{ForwardBindings, begin_instance_pass};
use super::forward_lists::{LIST_VARIANT_FLAGS, frame_lists, push_draw, variant_for};
use super::gbuffer::{InstancePipelines, depth_state, instance_pipelines};
use super::{Variants, lighting_flag_sets, pipeline_layout, texture_entry};
use crate::frame::{DebugView, FrameData, Transparency};
use crate::lights::{LightListBuilder, ObjectLightLists};
use crate::render::gpu_types::GpuInstance;
use crate::render::graph::pass::{FramePlan, Pass, PassContext};
use crate::render::graph::{PassDecl, Resource};
use crate::render::scene_gpu::{Draw, GrowableBuffer, MaterialKind, SceneGpu};
use crate::render::shader_lib::{ShaderVariant, create_module};
use crate::render::targets::{HDR_FORMAT, Target};

pub const PATH: &str = "transparent/transparent.wgsl";
pub const COMPOSITE_PATH: &str = "transparent/oit_composite.wgsl";

/// The OIT accumulation target: sum of weight × (premultiplied colour, alpha).
pub const ACCUMULATION_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;
/// The OIT revealage target: the product of (1 − alpha) over the pixel's layers.
pub const REVEALAGE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R16Float;

/// The material of instance `i`, clamped to the table as the GPU upload clamps it.
fn material_of(frame: &FrameData, i: usize) -> Option<&crate::scene::Material> {
    let m = frame.instances[i].material.0 as usize;
    let mats = &frame.assets.materials;
    mats.get(m.min(mats.len().saturating_sub(1)))
}

/// The visible instances with a blended material, back to front: (instance, squared
/// distance from the camera to its bounds' centre), farthest first, ties by index.
pub fn sorted_back_to_front(frame: &FrameData) -> Vec<(u32, f32)> {
    let eye = frame.view.position();
    let mut v: Vec<(u32, f32)> = frame
        .visible
        .iter()
        .copied()
        .filter(|&i| {
            (frame.instances[i as usize].mesh.0 as usize) < frame.assets.meshes.len()
                && material_of(frame, i as usize).is_some_and(|m| m.is_blended())
        })
        .map(|i| {
            let b = &frame.instances[i as usize].bounds;
            let c = if b.is_empty() {
                frame.instances[i as usize].world.w_axis.truncate()
            } else {
                (b.min + b.max) * 0.5
            };
            (i, c.distance_squared(eye))
        })
        .collect();
    v.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    v
}

/// Whether the frame has a visible blended instance to draw.
pub fn frame_has_transparent(frame: &FrameData) -> bool {
    frame.visible.iter().any(|&i| {
        (frame.instances[i as usize].mesh.0 as usize) < frame.assets.meshes.len()
            && material_of(frame, i as usize).is_some_and(|m| m.is_blended())
    })
}

/// The pass's instance table (`ids` = material, first light index, light count) in
/// back-to-front order, its light indices, draws and the list variant they share.
#[derive(Debug, Default)]
pub struct TransparentDraws {
    pub instances: Vec<GpuInstance>,
    pub light_indices: Vec<u32>,
    pub draws: Vec<Draw>,
    /// Index into `forward_lists::LIST_VARIANT_FLAGS`.
    pub variant: usize,
    /// Whether untextured, textured materials are drawn (`MaterialKind::maps`).
    pub kinds: [bool; 2],
    pub longest_list: usize,
}

/// Builds the sorted table: one draw per run of consecutive instances sharing mesh,
/// material and winding.
pub fn build_draws(
    frame: &FrameData,
    lists: &ObjectLightLists,
    material_count: u32,
) -> TransparentDraws {
    let mut out = TransparentDraws::default();
    for (slot, (i, _)) in sorted_back_to_front(frame).into_iter().enumerate() {
        let inst = &frame.instances[i as usize];
        let material = inst.material.0.min(material_count.saturating_sub(1));
        let mirrored = inst.world.determinant() < 0.0;
        let maps = material_of(frame, i as usize).is_some_and(|m| MaterialKind::of(m).maps);
        out.kinds[maps as usize] = true;
        let list = lists.for_object(i as usize);
        let mut g = GpuInstance::new(&inst.world, material);
        g.ids[1] = out.light_indices.len() as u32;
        g.ids[2] = list.len() as u32;
        out.light_indices.extend_from_slice(list);
        out.longest_list = out.longest_list.max(list.len());
        out.instances.push(g);
        push_draw(
            &mut out.draws,
            (inst.mesh.0, 0),
            material,
            mirrored,
            slot as u32,
        );
    }
    out.variant = variant_for(out.longest_list);
    out
}

/// What the sorted table depends on: the list inputs and the camera position.
type DrawKey = (super::forward_lists::ListInputs, [u32; 3], u32);

#[derive(Debug)]
pub struct TransparentPass {
    view_layout: wgpu::BindGroupLayout,
    bindings: ForwardBindings,
    /// Per flag set: the sorted (blended) or OIT pipelines.
    pipelines: Variants<InstancePipelines>,
    instances: GrowableBuffer,
    light_indices: GrowableBuffer,
    key: Option<DrawKey>,
    draws: TransparentDraws,
    version: u64,
    builder: LightListBuilder,
    composite_layout: wgpu::BindGroupLayout,
    composite: Option<wgpu::RenderPipeline>,
    /// The OIT targets and the composite's bind group, for one size.
    oit: Option<OitTargets>,
}

#[derive(Debug)]
struct OitTargets {
    size: (u32, u32),
    accumulation: Target,
    revealage: Target,
    group: wgpu::BindGroup,
}

/// Premultiplied-alpha blending over the destination.
const PREMULTIPLIED: wgpu::BlendState = wgpu::BlendState {
    color: wgpu::BlendComponent {
        src_factor: wgpu::BlendFactor::One,
        dst_factor: wgpu::BlendFactor::OneMinusSrcAlpha,
        operation: wgpu::BlendOperation::Add,
    },
    alpha: wgpu::BlendComponent {
        src_factor: wgpu::BlendFactor::Zero,
        dst_factor: wgpu::BlendFactor::One,
        operation: wgpu::BlendOperation::Add,
    },
};

/// The flag index of `plan_flags` among [`lighting_flag_sets`], `LIGHTMAPS` ignored (the
/// transparency pass lights every blended surface live).
fn lighting_index(plan_flags: &[&str]) -> usize {
    let rest: Vec<&str> = plan_flags
        .iter()
        .copied()
        .filter(|f| *f != "LIGHTMAPS")
        .collect();
    lighting_flag_sets(None)
        .iter()
        .position(|f| **f == *rest)
        .expect("plan flags come from LightingFlags::names")
}

/// The shader flags of the pass for lighting flags `lighting`, list variant `v`, mode,
/// and textured (`MAPS`) materials or not.
pub fn flags(lighting: usize, v: usize, mode: Transparency, maps: bool) -> &'static [&'static str] {
    let oit: &[&'static str] = if mode == Transparency::Oit {
        &["OIT"]
    } else {
        &[]
    };
    let kind: &[&'static str] = if maps { &["MAPS"] } else { &[] };
    let base = super::with_flags(lighting_flag_sets(None)[lighting], kind);
    super::with_flags(super::with_flags(base, &[LIST_VARIANT_FLAGS[v]]), oit)
}

impl TransparentPass {
    pub fn new(device: &wgpu::Device, view_layout: &wgpu::BindGroupLayout) -> TransparentPass {
        let storage = wgpu::BufferUsages::STORAGE;
        let unfiltered = wgpu::TextureSampleType::Float { filterable: false };
        TransparentPass {
            view_layout: view_layout.clone(),
            bindings: ForwardBindings::new(device, "transparent.scene", 1),
            pipelines: Variants::default(),
            instances: GrowableBuffer::new(
                device,
                "transparent.instances",
                storage | wgpu::BufferUsages::VERTEX,
            ),
            light_indices: GrowableBuffer::new(device, "transparent.light_indices", storage),
            key: None,
            draws: TransparentDraws::default(),
            version: 0,
            builder: LightListBuilder::new(),
            composite_layout: device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("transparent.composite"),
                entries: &[texture_entry(0, unfiltered), texture_entry(1, unfiltered)],
            }),
            composite: None,
            oit: None,
        }
    }

    /// Rebuilds the sorted table when the instances, lists or camera changed; returns
    /// the bytes uploaded.
    fn prepare(&mut self, cx: &PassContext<'_>) -> u64 {
        let frame = cx.plan.frame;
        let eye = frame.view.position();
        let key = (
            super::forward_lists::ListInputs::of(frame, cx.scene),
            [eye.x.to_bits(), eye.y.to_bits(), eye.z.to_bits()],
            cx.scene.material_count,
        );
        let mut bytes = 0;
        if self.key != Some(key) {
            let lists = frame_lists(frame, &mut self.builder);
            let mut d = build_draws(frame, lists, cx.scene.material_count);
            let mut instances = d.instances.clone();
            if instances.is_empty() {
                instances.push(bytemuck::Zeroable::zeroed());
            }
            let mut indices = d.light_indices.clone();
            if indices.is_empty() {
                indices.push(0);
            }
            let a = self
                .instances
                .write(cx.device, cx.queue, bytemuck::cast_slice(&instances));
            let b = self
                .light_indices
                .write(cx.device, cx.queue, bytemuck::cast_slice(&indices));
            self.version += (a || b) as u64;
            bytes = (instances.len() * size_of::<GpuInstance>() + indices.len() * 4) as u64;
            d.instances.clear();
            self.draws = d;
            self.key = Some(key);
        }
        self.bindings.prepare(
            cx.device,
            cx.scene,
            cx.counters,
            &self.instances.buffer,
            &[&self.light_indices.buffer],
            self.version,
        );
        bytes
    }

    fn prepare_oit(&mut self, device: &wgpu::Device, size: (u32, u32)) {
        if self.oit.as_ref().is_some_and(|o| o.size == size) {
            return;
        }
        let usage = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING;
        let target = |label, format| Target::new(device, label, format, size.0, size.1, usage);
        let accumulation = target("oit accumulation", ACCUMULATION_FORMAT);
        let revealage = target("oit revealage", REVEALAGE_FORMAT);
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("transparent.composite"),
            layout: &self.composite_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(&accumulation.view),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&revealage.view),
                },
            ],
        });
        self.oit = Some(OitTargets {
            size,
            accumulation,
            revealage,
            group,
        });
    }

    fn composite_pipeline(&mut self, device: &wgpu::Device) -> &wgpu::RenderPipeline {
        let layout = &self.composite_layout;
        self.composite.get_or_insert_with(|| {
            let variant = ShaderVariant::new(COMPOSITE_PATH, &[]);
            let module = create_module(device, &variant);
            let pl = pipeline_layout(device, COMPOSITE_PATH, &[layout]);
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(COMPOSITE_PATH),
                layout: Some(&pl),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some("fullscreen_vs"),
                    compilation_options: Default::default(),
                    buffers: &[],
                },
                primitive: wgpu::PrimitiveState::default(),
                depth_stencil: None,
                multisample: wgpu::MultisampleState::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some("fs"),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: HDR_FORMAT,
                        blend: Some(wgpu::BlendState {
                            color: wgpu::BlendComponent {
                                src_factor: wgpu::BlendFactor::SrcAlpha,
                                dst_factor: wgpu::BlendFactor::OneMinusSrcAlpha,
                                operation: wgpu::BlendOperation::Add,
                            },
                            alpha: PREMULTIPLIED.alpha,
                        }),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        })
    }

    fn run(&mut self, cx: &mut PassContext<'_>) {
        cx.stats.upload_bytes += self.prepare(cx);
        let mode = cx.plan.frame.view.settings.transparency;
        let lighting = lighting_index(cx.plan.flags);
        let kind_flags = [false, true].map(|maps| flags(lighting, self.draws.variant, mode, maps));
        let [scene_layout, material_layout] = self.bindings.layouts();
        let layouts = [&self.view_layout, scene_layout, material_layout];
        let oit = mode == Transparency::Oit;
        let device = cx.device;
        for (k, &f) in kind_flags.iter().enumerate() {
            if self.draws.kinds[k] {
                self.pipelines
                    .get(f, |f| build_pipelines(device, f, &layouts, oit));
            }
        }
        if oit {
            self.prepare_oit(device, (cx.targets.width, cx.targets.height));
            self.composite_pipeline(device);
        }
        let pipelines: [Option<&InstancePipelines>; 2] = std::array::from_fn(|k| {
            self.draws.kinds[k].then(|| self.pipelines.built(kind_flags[k]))
        });
        let name = if oit {
            "transparent_accumulate"
        } else {
            "transparent"
        };
        let timestamps = cx.timer.pass_writes(name);
        let switches;
        {
            let mut pass = match &self.oit {
                Some(o) if oit => {
                    let attachment = |view, clear| {
                        Some(wgpu::RenderPassColorAttachment {
                            view,
                            depth_slice: None,
                            resolve_target: None,
                            ops: wgpu::Operations {
                                load: wgpu::LoadOp::Clear(clear),
                                store: wgpu::StoreOp::Store,
                            },
                        })
                    };
                    cx.encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                        label: Some(name),
                        color_attachments: &[
                            attachment(&o.accumulation.view, wgpu::Color::TRANSPARENT),
                            attachment(&o.revealage.view, wgpu::Color::WHITE),
                        ],
                        depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                            view: &cx.targets.depth.view,
                            depth_ops: None,
                            stencil_ops: None,
                        }),
                        timestamp_writes: timestamps,
                        occlusion_query_set: None,
                        multiview_mask: None,
                    })
                }
                _ => begin_instance_pass(
                    cx.encoder,
                    name,
                    &cx.targets.hdr().view,
                    None,
                    &cx.targets.depth.view,
                    false,
                    timestamps,
                ),
            };
            let groups = self.bindings.bind(&mut pass, cx.view_group);
            switches = draw_sorted(&mut pass, cx.scene, &self.draws.draws, &pipelines, groups);
        }
        if let (true, Some(o), Some(composite)) = (oit, &self.oit, &self.composite) {
            let timestamps = cx.timer.pass_writes("transparent_composite");
            let mut pass = begin_instance_pass_no_depth(
                cx.encoder,
                "transparent_composite",
                &cx.targets.hdr().view,
                timestamps,
            );
            pass.set_pipeline(composite);
            pass.set_bind_group(0, &o.group, &[]);
            pass.draw(0..3, 0..1);
        }
        let t = &mut cx.stats.transparency;
        t.mode = mode.name();
        t.instances = self.draws.draws.iter().map(|d| d.instance_count).sum();
        t.draws = self.draws.draws.len() as u32;
        t.pipeline_switches = switches;
        t.list_variant = ["4", "8", "16", "32", "any"][self.draws.variant];
        t.longest_list = self.draws.longest_list as u32;
    }
}

/// The pass's pipelines of shader flags `f`: premultiplied blending onto HDR, or under
/// `oit` additive accumulation and multiplicative revealage.
fn build_pipelines(
    device: &wgpu::Device,
    f: &'static [&'static str],
    layouts: &[&wgpu::BindGroupLayout],
    oit: bool,
) -> InstancePipelines {
    let variant = ShaderVariant::new(PATH, f);
    let depth = depth_state(wgpu::CompareFunction::Greater, false);
    let additive = wgpu::BlendComponent {
        src_factor: wgpu::BlendFactor::One,
        dst_factor: wgpu::BlendFactor::One,
        operation: wgpu::BlendOperation::Add,
    };
    if oit {
        let targets = [
            Some(wgpu::ColorTargetState {
                format: ACCUMULATION_FORMAT,
                blend: Some(wgpu::BlendState {
                    color: additive,
                    alpha: additive,
                }),
                write_mask: wgpu::ColorWrites::ALL,
            }),
            Some(wgpu::ColorTargetState {
                format: REVEALAGE_FORMAT,
                blend: Some(wgpu::BlendState {
                    color: wgpu::BlendComponent {
                        src_factor: wgpu::BlendFactor::Zero,
                        dst_factor: wgpu::BlendFactor::OneMinusSrc,
                        operation: wgpu::BlendOperation::Add,
                    },
                    alpha: wgpu::BlendComponent::REPLACE,
                }),
                write_mask: wgpu::ColorWrites::ALL,
            }),
        ];
        instance_pipelines(device, &variant, layouts, Some(("fs", &targets)), depth)
    } else {
        let targets = [Some(wgpu::ColorTargetState {
            format: HDR_FORMAT,
            blend: Some(PREMULTIPLIED),
            write_mask: wgpu::ColorWrites::ALL,
        })];
        instance_pipelines(device, &variant, layouts, Some(("fs", &targets)), depth)
    }
}

/// A render pass loading `target`, without depth.
fn begin_instance_pass_no_depth<'e>(
    encoder: &'e mut wgpu::CommandEncoder,
    label: &str,
    target: &wgpu::TextureView,
    timestamps: Option<wgpu::RenderPassTimestampWrites<'_>>,
) -> wgpu::RenderPass<'e> {
    encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view: target,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations {
                load: wgpu::LoadOp::Load,
                store: wgpu::StoreOp::Store,
            },
        })],
        depth_stencil_attachment: None,
        timestamp_writes: timestamps,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}

/// Issues `draws` in order, setting a pipeline or material group only when it changes;
/// returns the pipeline changes after the first.
fn draw_sorted(
    pass: &mut wgpu::RenderPass<'_>,
    scene: &SceneGpu,
    draws: &[Draw],
    pipelines: &[Option<&InstancePipelines>; 2],
    groups: &[wgpu::BindGroup],
) -> u32 {
    let mut last_pipeline: Option<*const wgpu::RenderPipeline> = None;
    let mut last_material = None;
    let mut switches = 0;
    for d in draws {
        let mesh = &scene.meshes[d.mesh as usize];
        if mesh.index_count == 0 {
            continue;
        }
        let kind: MaterialKind = scene
            .material_kinds
            .get(d.material as usize)
            .copied()
            .unwrap_or_default();
        let Some(p) = pipelines[kind.maps as usize] else {
            continue;
        };
        let p = p.get(d.mirrored, kind.double_sided);
        if last_pipeline != Some(p as *const _) {
            switches += last_pipeline.is_some() as u32;
            pass.set_pipeline(p);
            last_pipeline = Some(p);
        }
        if last_material != Some(d.material) {
            if let Some(g) = groups.get(d.material as usize) {
                pass.set_bind_group(2, g, &[]);
            }
            last_material = Some(d.material);
        }
        pass.set_vertex_buffer(0, mesh.vertices.slice(..));
        if kind.maps {
            pass.set_vertex_buffer(2, mesh.surface.slice(..));
        }
        pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
        pass.draw_indexed(
            0..mesh.index_count,
            0,
            d.first_instance..d.first_instance + d.instance_count,
        );
    }
    switches
}

/// Why the pass does not run this frame, if it does not.
pub fn skip_reason(plan: &FramePlan<'_>) -> Option<String> {
    if plan.debug_view() == DebugView::LightHeatmap {
        return Some(
            "the light heat map shows the opaque lighting's evaluations (the stats count \
             the transparent ones)"
                .into(),
        );
    }
    plan.lit_skip().or_else(|| {
        (!frame_has_transparent(plan.frame))
            .then(|| "the frame has no visible blended (alphaMode BLEND) instance".into())
    })
}

impl Pass for TransparentPass {
    fn name(&self) -> &'static str {
        "transparent"
    }

    fn declare(&self, plan: &FramePlan<'_>) -> PassDecl {
        let oit = plan.frame.view.settings.transparency == Transparency::Oit;
        let d = PassDecl::new()
            .reads([Resource::HDR, Resource::DEPTH])
            .reads(plan.shadow_reads())
            .writes([Resource::HDR])
            .in_place()
            .skip_if(skip_reason(plan));
        if oit {
            d.subpass("transparent_accumulate")
                .subpass("transparent_composite")
        } else {
            d
        }
    }

    fn record(&mut self, cx: &mut PassContext<'_>) {
        self.run(cx);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_put_the_list_variant_and_mode_last() {
        for (li, set) in lighting_flag_sets(None).iter().enumerate() {
            let f = flags(li, 2, Transparency::Oit, true);
            assert_eq!(&f[..set.len()], *set);
            assert_eq!(&f[set.len()..], ["MAPS", "LIST_16", "OIT"]);
            let f = flags(li, 4, Transparency::Sorted, false);
            assert_eq!(&f[set.len()..], ["LIST_ANY"]);
        }
        assert_eq!(lighting_index(&["SHADOWS", "LIGHTMAPS"]), 4);
    }
}
