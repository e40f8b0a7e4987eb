//! Rasterises visible instances into the material-ID G-buffer. The instance pipeline,
//! material bind groups and draw loop here are shared with the forward passes.

use super::{storage_entry, texture_entry};
use crate::frame::LightmapFilter;
use crate::render::gbuffer::{
    ALBEDO_FORMAT, BAKED_FORMAT, DEPTH_FORMAT, EMISSION_FORMAT, NORMAL_MATERIAL_FORMAT,
    SURFACE_FORMAT,
};
use crate::render::geometry::IndirectGroup;
use crate::render::graph::pass::{FramePlan, Pass, PassContext};
use crate::render::graph::{PassDecl, Resource};
use crate::render::scene_gpu::{
    Draw, LIGHTMAPPED_VERTEX_STRIDE, MATERIAL_MAPS_STRIDE, MaterialKind, SURFACE_VERTEX_STRIDE,
    SceneGpu, VERTEX_STRIDE,
};
use crate::render::shader_lib::{ShaderVariant, create_module};
use crate::render::textures::MATERIAL_MAPS_SIZE;

/// The G-buffer shader.
pub const PATH: &str = "gbuffer/gbuffer.wgsl";

/// The G-buffer pass's flag combinations: per material kind ([`KIND_FLAGS`](super::KIND_FLAGS)), plain, with
/// the baked target (`LIGHTMAPS`), lightmapped (`LIGHTMAPPED`, bilinear or `BICUBIC`), each
/// with and without the emission target (`EMISSION`).
pub fn variants() -> Vec<ShaderVariant> {
    let mut v = Vec::new();
    for kind in super::KIND_FLAGS {
        for extra in [
            &[][..],
            &["LIGHTMAPS"],
            &["LIGHTMAPS", "LIGHTMAPPED"],
            &["LIGHTMAPS", "LIGHTMAPPED", "BICUBIC"],
        ] {
            for emission in [&[][..], &["EMISSION"]] {
                let kind: &'static [&'static str] = super::with_flags(&[], kind);
                let flags = super::with_flags(super::with_flags(kind, extra), emission);
                v.push(ShaderVariant::new(PATH, flags));
            }
        }
    }
    v
}

/// The vertex buffer slot of the instance table: per-instance attributes (locations
/// 8..=15, `VertexIn` in `common/instance.wgsl`) rather than storage-buffer loads, which
/// SIMD drivers such as lavapipe make lane by lane for every vertex.
pub(crate) const INSTANCE_VERTEX_BUFFER: u32 = 1;

/// [`GpuInstance`](crate::render::gpu_types::GpuInstance) as instance-rate attributes:
/// the four columns of `world_from_object`, the three of `normal_from_object`, `ids`.
const INSTANCE_ATTRIBUTES: [wgpu::VertexAttribute; 8] = wgpu::vertex_attr_array![
    8 => Float32x4, 9 => Float32x4, 10 => Float32x4, 11 => Float32x4,
    12 => Float32x4, 13 => Float32x4, 14 => Float32x4, 15 => Uint32x4,
];

/// Group 2 of every instance pipeline: the material's five textures with their
/// samplers, and its `MaterialMaps` (read by `MAPS` variants only).
pub(crate) fn material_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    let mut entries = Vec::new();
    for slot in 0..5 {
        entries.push(texture_entry(
            2 * slot,
            wgpu::TextureSampleType::Float { filterable: true },
        ));
        entries.push(wgpu::BindGroupLayoutEntry {
            binding: 2 * slot + 1,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
            count: None,
        });
    }
    // The vertex stage too: the alpha-tested shadow casters transform their UVs there.
    entries.push(wgpu::BindGroupLayoutEntry {
        binding: 10,
        visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: wgpu::BufferSize::new(MATERIAL_MAPS_SIZE),
        },
        count: None,
    });
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("instance.material"),
        entries: &entries,
    })
}

/// The sampler of unbound texture slots (never read).
pub(crate) fn base_color_sampler(device: &wgpu::Device) -> wgpu::Sampler {
    device.create_sampler(&wgpu::SamplerDescriptor {
        label: Some("unbound slot"),
        ..Default::default()
    })
}

/// Per material: the bind group of its textures, samplers and maps (white and the
/// placeholder sampler in unbound slots).
pub(crate) fn material_groups(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    sampler: &wgpu::Sampler,
    scene: &SceneGpu,
) -> Vec<wgpu::BindGroup> {
    let Some(maps) = &scene.material_maps else {
        return Vec::new();
    };
    (0..scene.material_count as usize)
        .map(|m| {
            let slots = scene.material_slots.get(m).copied().unwrap_or_default();
            let mut entries = Vec::with_capacity(11);
            for (k, slot) in slots.iter().enumerate() {
                let (view, samp) = match slot {
                    Some((t, srgb, s)) => {
                        let tex = &scene.textures[*t];
                        (
                            if *srgb { &tex.srgb } else { &tex.linear },
                            scene.samplers.cached(s).unwrap_or(sampler),
                        )
                    }
                    None => (&scene.white, sampler),
                };
                entries.push(wgpu::BindGroupEntry {
                    binding: 2 * k as u32,
                    resource: wgpu::BindingResource::TextureView(view),
                });
                entries.push(wgpu::BindGroupEntry {
                    binding: 2 * k as u32 + 1,
                    resource: wgpu::BindingResource::Sampler(samp),
                });
            }
            let offset = (m as u64) * MATERIAL_MAPS_STRIDE;
            let offset = if offset + MATERIAL_MAPS_SIZE <= maps.size() {
                offset
            } else {
                0
            };
            entries.push(wgpu::BindGroupEntry {
                binding: 10,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: maps,
                    offset,
                    size: wgpu::BufferSize::new(MATERIAL_MAPS_SIZE),
                }),
            });
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("instance.material"),
                layout,
                entries: &entries,
            })
        })
        .collect()
}

/// An instance pipeline per face culling: counter-clockwise front faces, clockwise
/// (mirrored instances), and none (double-sided materials). `fragment` is `None` for a
/// depth-only pipeline. `MAPS` variants (not lightmapped) also read vertex buffer 2.
pub(crate) fn instance_pipelines(
    device: &wgpu::Device,
    variant: &ShaderVariant,
    layouts: &[&wgpu::BindGroupLayout],
    fragment: Option<(&str, &[Option<wgpu::ColorTargetState>])>,
    depth: wgpu::DepthStencilState,
) -> InstancePipelines {
    instance_pipelines_with(
        device,
        variant,
        layouts,
        fragment,
        depth,
        wgpu::VertexBufferLayout {
            array_stride: VERTEX_STRIDE,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x2],
        },
    )
}

/// Pipelines of one shader variant for each face culling (see [`instance_pipelines`]).
#[derive(Debug)]
pub struct InstancePipelines([wgpu::RenderPipeline; 3]);

impl InstancePipelines {
    pub fn get(&self, mirrored: bool, double_sided: bool) -> &wgpu::RenderPipeline {
        &self.0[if double_sided { 2 } else { mirrored as usize }]
    }
}

/// [`instance_pipelines`] with another vertex buffer layout.
fn instance_pipelines_with(
    device: &wgpu::Device,
    variant: &ShaderVariant,
    layouts: &[&wgpu::BindGroupLayout],
    fragment: Option<(&str, &[Option<wgpu::ColorTargetState>])>,
    depth: wgpu::DepthStencilState,
    vertex_layout: wgpu::VertexBufferLayout<'_>,
) -> InstancePipelines {
    let module = create_module(device, variant);
    let layout = super::pipeline_layout(device, variant.path, layouts);
    let surface = variant.flags.contains(&"MAPS") && !variant.flags.contains(&"LIGHTMAPPED");
    let label = variant.label();
    let pipeline = |cull_mode, front_face| {
        let mut buffers = vec![
            Some(vertex_layout.clone()),
            Some(wgpu::VertexBufferLayout {
                array_stride: size_of::<crate::render::gpu_types::GpuInstance>() as u64,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &INSTANCE_ATTRIBUTES,
            }),
        ];
        if surface {
            buffers.push(Some(wgpu::VertexBufferLayout {
                array_stride: SURFACE_VERTEX_STRIDE,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &SURFACE_ATTRIBUTES,
            }));
        }
        device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(&label),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs"),
                compilation_options: Default::default(),
                buffers: &buffers,
            },
            primitive: wgpu::PrimitiveState {
                cull_mode,
                front_face,
                ..Default::default()
            },
            depth_stencil: Some(depth.clone()),
            multisample: wgpu::MultisampleState::default(),
            fragment: fragment.map(|(entry, targets)| wgpu::FragmentState {
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                targets,
            }),
            multiview_mask: None,
            cache: None,
        })
    };
    InstancePipelines([
        pipeline(Some(wgpu::Face::Back), wgpu::FrontFace::Ccw),
        pipeline(Some(wgpu::Face::Back), wgpu::FrontFace::Cw),
        pipeline(None, wgpu::FrontFace::Ccw),
    ])
}

/// Vertex buffer 2 (`SURFACE_VERTEX_STRIDE`): tangent, UV set 1.
const SURFACE_ATTRIBUTES: [wgpu::VertexAttribute; 2] =
    wgpu::vertex_attr_array![4 => Float32x4, 5 => Float32x2];

/// Reverse-Z depth test `compare`, writing depth when `write`.
pub(crate) fn depth_state(compare: wgpu::CompareFunction, write: bool) -> wgpu::DepthStencilState {
    wgpu::DepthStencilState {
        format: DEPTH_FORMAT,
        depth_write_enabled: Some(write),
        depth_compare: Some(compare),
        stencil: Default::default(),
        bias: Default::default(),
    }
}

/// Issues `draws` (of `scene`'s meshes), with groups 0 and 1 already set; sets group 2
/// per material and the pipeline `pipelines` gives for the material's kind.
pub(crate) fn draw_instances<'p>(
    pass: &mut wgpu::RenderPass<'_>,
    scene: &SceneGpu,
    draws: &[Draw],
    mut pipelines: impl FnMut(MaterialKind) -> &'p InstancePipelines,
    groups: &[wgpu::BindGroup],
) {
    for d in draws {
        if let Some((first, count)) = bind_draw(pass, scene, d, &mut pipelines, groups) {
            pass.draw_indexed(
                first..first + count,
                0,
                d.first_instance..d.first_instance + d.instance_count,
            );
        }
    }
}

/// The G-buffer's indirect draws (occlusion culling): each group's state, then its
/// run of `args` entries.
fn draw_indirect<'p>(
    pass: &mut wgpu::RenderPass<'_>,
    scene: &SceneGpu,
    indirect: &[IndirectGroup],
    args: &wgpu::Buffer,
    mut pipelines: impl FnMut(MaterialKind) -> &'p InstancePipelines,
    groups: &[wgpu::BindGroup],
) {
    const STRIDE: u64 = size_of::<wgpu::util::DrawIndexedIndirectArgs>() as u64;
    for g in indirect {
        if bind_draw(pass, scene, &g.draw, &mut pipelines, groups).is_some() {
            pass.multi_draw_indexed_indirect(args, g.first as u64 * STRIDE, g.count);
        }
    }
}

/// Sets `d`'s pipeline, material and mesh buffers; its level's (first index, count),
/// or `None` for an empty mesh.
fn bind_draw<'p>(
    pass: &mut wgpu::RenderPass<'_>,
    scene: &SceneGpu,
    d: &Draw,
    pipelines: &mut impl FnMut(MaterialKind) -> &'p InstancePipelines,
    groups: &[wgpu::BindGroup],
) -> Option<(u32, u32)> {
    let mesh = &scene.meshes[d.mesh as usize];
    if mesh.index_count == 0 {
        return None;
    }
    let kind = scene
        .material_kinds
        .get(d.material as usize)
        .copied()
        .unwrap_or_default();
    pass.set_pipeline(pipelines(kind).get(d.mirrored, kind.double_sided));
    if let Some(g) = groups.get(d.material as usize) {
        pass.set_bind_group(2, g, &[]);
    }
    pass.set_vertex_buffer(0, mesh.vertices.slice(..));
    if kind.maps {
        pass.set_vertex_buffer(2, mesh.surface.slice(..));
    }
    pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
    Some(
        mesh.lods
            .get(d.lod as usize)
            .copied()
            .unwrap_or((0, mesh.index_count)),
    )
}

/// The variant keys of the material kinds `scene` draws, by
/// [`kind_index`](super::kind_index): `key` turns a kind's flags into its variant's.
fn kind_keys(
    scene: &SceneGpu,
    key: impl Fn(&'static [&'static str]) -> &'static [&'static str],
) -> [Option<&'static [&'static str]>; 3] {
    std::array::from_fn(|i| scene.kinds_used[i].then(|| key(super::KIND_FLAGS[i])))
}

/// Builds, on first use, the pipelines of every material kind `scene` draws (see
/// [`kind_keys`]); [`kind_table`] then finds them.
pub(crate) fn prepare_kinds<P>(
    variants: &mut super::Variants<P>,
    scene: &SceneGpu,
    key: impl Fn(&'static [&'static str]) -> &'static [&'static str],
    mut build: impl FnMut(&'static [&'static str]) -> P,
) {
    for k in kind_keys(scene, key).into_iter().flatten() {
        variants.get(k, &mut build);
    }
}

/// The pipelines [`prepare_kinds`] built, by [`kind_index`](super::kind_index), looked up
/// once per pass rather than per draw.
pub(crate) fn kind_table<'a, P>(
    variants: &'a super::Variants<P>,
    scene: &SceneGpu,
    key: impl Fn(&'static [&'static str]) -> &'static [&'static str],
) -> [Option<&'a P>; 3] {
    kind_keys(scene, key).map(|k| k.map(|k| variants.built(k)))
}

/// The entry of `table` for draws of `kind`.
pub(crate) fn for_kind<'a, P>(table: &[Option<&'a P>; 3], kind: MaterialKind) -> &'a P {
    table[super::kind_index(kind)].expect("kind_table covers every kind the scene draws")
}

#[derive(Debug)]
pub struct GBufferPass {
    /// Per flag combination ([`variants`]): its pipelines for each face culling.
    pipelines: super::Variants<InstancePipelines>,
    scene_layout: wgpu::BindGroupLayout,
    material_layout: wgpu::BindGroupLayout,
    /// Frames with lightmaps: the atlas layout and bind groups.
    lightmaps: Option<LightmapBindings>,
    sampler: wgpu::Sampler,
    scene_group: Option<(u64, wgpu::BindGroup)>,
    /// Per material: the bind group of its maps.
    material_groups: Option<(u64, Vec<wgpu::BindGroup>)>,
    view_layout: wgpu::BindGroupLayout,
    /// Built on the first frame that culls.
    occlusion: Option<super::occlusion::OcclusionPipelines>,
}

#[derive(Debug)]
struct LightmapBindings {
    atlas_layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    /// Per atlas, keyed by `SceneGpu::lightmaps_version`.
    atlas_groups: Option<(u64, Vec<wgpu::BindGroup>)>,
}

/// The G-buffer's colour targets: albedo + occlusion, normal + material ID, roughness +
/// metallic, under `LIGHTMAPS` the baked target (3) and under `EMISSION` the emission
/// target (4).
fn targets(lightmaps: bool, emission: bool) -> Vec<Option<wgpu::ColorTargetState>> {
    let mut t = vec![
        Some(ALBEDO_FORMAT.into()),
        Some(NORMAL_MATERIAL_FORMAT.into()),
        Some(SURFACE_FORMAT.into()),
        lightmaps.then(|| BAKED_FORMAT.into()),
    ];
    if emission {
        t.push(Some(EMISSION_FORMAT.into()));
    }
    while t.last().is_some_and(Option::is_none) {
        t.pop();
    }
    t
}

impl GBufferPass {
    pub fn new(device: &wgpu::Device, view_layout: &wgpu::BindGroupLayout) -> GBufferPass {
        let vf = wgpu::ShaderStages::VERTEX_FRAGMENT;
        let scene_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("gbuffer.scene"),
            entries: &[storage_entry(0, vf), storage_entry(1, vf)],
        });
        GBufferPass {
            pipelines: Default::default(),
            material_layout: material_layout(device),
            scene_layout,
            lightmaps: None,
            sampler: base_color_sampler(device),
            scene_group: None,
            material_groups: None,
            view_layout: view_layout.clone(),
            occlusion: None,
        }
    }

    /// The pipelines of `flags`, built on first use.
    fn pipelines(&mut self, device: &wgpu::Device, flags: &'static [&'static str]) {
        let lightmapped = flags.contains(&"LIGHTMAPPED");
        let lightmaps = flags.contains(&"LIGHTMAPS");
        let emission = flags.contains(&"EMISSION");
        let atlas = self.lightmaps.as_ref().map(|l| &l.atlas_layout);
        let (view, scene, material) =
            (&self.view_layout, &self.scene_layout, &self.material_layout);
        self.pipelines.get(flags, |flags| {
            let variant = ShaderVariant::new(PATH, flags);
            let mut layouts = vec![view, scene, material];
            let targets = targets(lightmaps, emission);
            let depth = depth_state(wgpu::CompareFunction::Greater, true);
            if lightmapped {
                layouts.push(atlas.expect("lightmap bindings prepared"));
                instance_pipelines_with(
                    device,
                    &variant,
                    &layouts,
                    Some(("fs", &targets)),
                    depth,
                    wgpu::VertexBufferLayout {
                        array_stride: LIGHTMAPPED_VERTEX_STRIDE,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x2, 3 => Float32x2],
                    },
                )
            } else {
                instance_pipelines(device, &variant, &layouts, Some(("fs", &targets)), depth)
            }
        });
    }

    fn prepare_lightmaps(&mut self, device: &wgpu::Device, scene: &SceneGpu) {
        let lm = self.lightmaps.get_or_insert_with(|| {
            let atlas_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("gbuffer.lightmap"),
                entries: &[
                    texture_entry(0, wgpu::TextureSampleType::Float { filterable: true }),
                    wgpu::BindGroupLayoutEntry {
                        binding: 1,
                        visibility: wgpu::ShaderStages::FRAGMENT,
                        ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                        count: None,
                    },
                ],
            });
            // Bilinear between texel centres, clamped at the border: `bake::bilinear`.
            let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
                label: Some("lightmap"),
                mag_filter: wgpu::FilterMode::Linear,
                min_filter: wgpu::FilterMode::Linear,
                ..Default::default()
            });
            LightmapBindings {
                atlas_layout,
                sampler,
                atlas_groups: None,
            }
        });
        if lm.atlas_groups.as_ref().map(|g| g.0) != Some(scene.lightmaps_version) {
            let groups = scene
                .lightmap_atlases
                .iter()
                .map(|view| {
                    device.create_bind_group(&wgpu::BindGroupDescriptor {
                        label: Some("gbuffer.lightmap"),
                        layout: &lm.atlas_layout,
                        entries: &[
                            wgpu::BindGroupEntry {
                                binding: 0,
                                resource: wgpu::BindingResource::TextureView(view),
                            },
                            wgpu::BindGroupEntry {
                                binding: 1,
                                resource: wgpu::BindingResource::Sampler(&lm.sampler),
                            },
                        ],
                    })
                })
                .collect();
            lm.atlas_groups = Some((scene.lightmaps_version, groups));
        }
    }

    fn prepare(&mut self, device: &wgpu::Device, scene: &SceneGpu) {
        if self.scene_group.as_ref().map(|g| g.0) != Some(scene.bindings_version) {
            let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("gbuffer.scene"),
                layout: &self.scene_layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: scene.instances.buffer.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: scene.materials.buffer.as_entire_binding(),
                    },
                ],
            });
            self.scene_group = Some((scene.bindings_version, group));
        }
        if self.material_groups.as_ref().map(|g| g.0) != Some(scene.bindings_version) {
            let groups = material_groups(device, &self.material_layout, &self.sampler, scene);
            self.material_groups = Some((scene.bindings_version, groups));
        }
    }

    /// Clears and fills the G-buffer with the scene's draws.
    fn run(&mut self, cx: &mut PassContext<'_>) {
        self.prepare(cx.device, cx.scene);
        let baked_target = cx.targets.baked.as_ref();
        let lightmaps = baked_target.is_some();
        if lightmaps {
            self.prepare_lightmaps(cx.device, cx.scene);
        }
        let emission: &[&'static str] = if cx.targets.emission.is_some() {
            &["EMISSION"]
        } else {
            &[]
        };
        let lm_flags: &[&'static str] = if lightmaps { &["LIGHTMAPS"] } else { &[] };
        let bicubic = cx.scene.lightmap_filter == LightmapFilter::Bicubic;
        let lightmapped_flags: &[&'static str] = if bicubic {
            &["LIGHTMAPS", "LIGHTMAPPED", "BICUBIC"]
        } else {
            &["LIGHTMAPS", "LIGHTMAPPED"]
        };
        let lm_flags = super::with_flags(super::with_flags(&[], lm_flags), emission);
        let lightmapped_flags =
            super::with_flags(super::with_flags(&[], lightmapped_flags), emission);
        // Build every pipeline this frame draws with before the pass borrows them.
        let unbaked_key = |kind| super::with_flags(kind, lm_flags);
        let lightmapped_key = |kind| super::with_flags(kind, lightmapped_flags);
        let lightmapped = lightmaps && !cx.scene.lightmap_draws.is_empty();
        for k in kind_keys(cx.scene, unbaked_key).into_iter().flatten() {
            self.pipelines(cx.device, k);
        }
        if lightmapped {
            for k in kind_keys(cx.scene, lightmapped_key).into_iter().flatten() {
                self.pipelines(cx.device, k);
            }
        }
        let ops = |clear: bool| wgpu::Operations {
            load: if clear {
                wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT)
            } else {
                wgpu::LoadOp::Load
            },
            store: wgpu::StoreOp::Store,
        };
        let attachments = |clear: bool| {
            let target = |view| {
                Some(wgpu::RenderPassColorAttachment {
                    view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: ops(clear),
                })
            };
            let mut a = vec![
                target(&cx.targets.albedo.view),
                target(&cx.targets.normal_material.view),
                target(&cx.targets.surface.view),
            ];
            a.push(baked_target.and_then(|t| target(&t.view)));
            if let Some(t) = &cx.targets.emission {
                a.push(target(&t.view));
            }
            while a.last().is_some_and(Option::is_none) {
                a.pop();
            }
            a
        };
        let depth_ops = |clear: bool| wgpu::RenderPassDepthStencilAttachment {
            view: &cx.targets.depth.view,
            depth_ops: Some(wgpu::Operations {
                load: if clear {
                    wgpu::LoadOp::Clear(0.0)
                } else {
                    wgpu::LoadOp::Load
                },
                store: wgpu::StoreOp::Store,
            }),
            stencil_ops: None,
        };
        let groups = &self.material_groups.as_ref().expect("prepared").1;
        let unbaked = kind_table(&self.pipelines, cx.scene, unbaked_key);
        let scene_group = &self.scene_group.as_ref().expect("prepared").1;
        let Some(occ) = &cx.scene.occlusion else {
            let timestamps = cx.timer.pass_writes("gbuffer");
            let mut pass = cx.encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("gbuffer"),
                color_attachments: &attachments(true),
                depth_stencil_attachment: Some(depth_ops(true)),
                timestamp_writes: timestamps,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, cx.view_group, &[]);
            pass.set_bind_group(1, scene_group, &[]);
            // The view's levels of detail (`render::geometry`).
            let (instances, draws) = if cx.scene.gbuffer_reduced {
                (&cx.scene.gbuffer_instances.buffer, &cx.scene.gbuffer_draws)
            } else {
                (&cx.scene.instances.buffer, &cx.scene.draws)
            };
            pass.set_vertex_buffer(INSTANCE_VERTEX_BUFFER, instances.slice(..));
            draw_instances(
                &mut pass,
                cx.scene,
                draws,
                |kind| for_kind(&unbaked, kind),
                groups,
            );
            pass.set_vertex_buffer(INSTANCE_VERTEX_BUFFER, cx.scene.instances.buffer.slice(..));
            self.draw_lightmapped(&mut pass, cx.scene, lightmapped, lightmapped_key, groups);
            return;
        };
        // Two phases (`render::geometry`): last frame's visible instances and the
        // lightmapped ones, the occlusion test against their depth, then the instances
        // it found visible that the first phase missed. One timing spans all of it.
        let culling = self
            .occlusion
            .get_or_insert_with(|| super::occlusion::OcclusionPipelines::new(cx.device));
        let span = cx.timer.span_slot("gbuffer").map(|(qs, s)| (qs.clone(), s));
        let cull_group = culling.prepare(
            cx.device,
            cx.encoder,
            occ,
            span.as_ref()
                .map(|(qs, s)| wgpu::ComputePassTimestampWrites {
                    query_set: qs,
                    beginning_of_pass_write_index: Some(2 * s),
                    end_of_pass_write_index: None,
                }),
        );
        for early in [true, false] {
            let mut pass = cx.encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some(if early { "gbuffer" } else { "gbuffer late" }),
                color_attachments: &attachments(early),
                depth_stencil_attachment: Some(depth_ops(early)),
                timestamp_writes: span.as_ref().filter(|_| !early).map(|(qs, s)| {
                    wgpu::RenderPassTimestampWrites {
                        query_set: qs,
                        beginning_of_pass_write_index: None,
                        end_of_pass_write_index: Some(2 * s + 1),
                    }
                }),
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, cx.view_group, &[]);
            pass.set_bind_group(1, scene_group, &[]);
            pass.set_vertex_buffer(INSTANCE_VERTEX_BUFFER, cx.scene.instances.buffer.slice(..));
            draw_indirect(
                &mut pass,
                cx.scene,
                &occ.groups,
                if early { &occ.early } else { &occ.late },
                |kind| for_kind(&unbaked, kind),
                groups,
            );
            if early {
                self.draw_lightmapped(&mut pass, cx.scene, lightmapped, lightmapped_key, groups);
                drop(pass);
                let culling = self.occlusion.as_ref().expect("built above");
                culling.cull(
                    cx.device,
                    cx.encoder,
                    occ,
                    &cull_group,
                    &cx.targets.depth.view,
                );
            }
        }
    }

    /// The lightmapped instances' draws (never reduced: their corners carry atlas UVs).
    fn draw_lightmapped(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        scene: &SceneGpu,
        lightmapped: bool,
        lightmapped_key: impl Fn(&'static [&'static str]) -> &'static [&'static str],
        groups: &[wgpu::BindGroup],
    ) {
        let (true, Some(vertices), Some(lm)) =
            (lightmapped, &scene.lightmap_vertices, &self.lightmaps)
        else {
            return;
        };
        let baked = kind_table(&self.pipelines, scene, lightmapped_key);
        let Some((_, atlas_groups)) = &lm.atlas_groups else {
            return;
        };
        pass.set_vertex_buffer(0, vertices.slice(..));
        for d in &scene.lightmap_draws {
            let Some(atlas) = atlas_groups.get(d.atlas as usize) else {
                continue;
            };
            let kind = scene
                .material_kinds
                .get(d.material as usize)
                .copied()
                .unwrap_or_default();
            pass.set_pipeline(for_kind(&baked, kind).get(d.mirrored, kind.double_sided));
            if let Some(g) = groups.get(d.material as usize) {
                pass.set_bind_group(2, g, &[]);
            }
            pass.set_bind_group(3, atlas, &[]);
            pass.draw(
                d.first_vertex..d.first_vertex + d.vertex_count,
                d.instance..d.instance + 1,
            );
        }
    }
}

impl Pass for GBufferPass {
    fn name(&self) -> &'static str {
        "gbuffer"
    }

    fn declare(&self, plan: &FramePlan<'_>) -> PassDecl {
        let lightmaps = plan.frame.lightmaps.is_some();
        let method = plan.method;
        PassDecl::new()
            .writes(Resource::GBUFFER)
            .writes(lightmaps.then_some(Resource::BAKED))
            .subpass("gbuffer")
            .subpass_unless(
                "gbuffer_baked",
                (!lightmaps).then(|| {
                    "the frame has no lightmaps: the G-buffer has no baked target".to_string()
                }),
            )
            .skip_if((plan.lit && !method.is_deferred()).then(|| {
                format!(
                    "lighting method {} shades while rasterising; the G-buffer is only \
                     filled for a G-buffer debug view",
                    method.name()
                )
            }))
    }

    fn record(&mut self, cx: &mut PassContext<'_>) {
        self.run(cx);
    }
}
