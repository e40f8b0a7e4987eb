//! Rasterises visible instances into the material-ID G-buffer. The instance pipeline,
//! material bind groups and draw loop here are shared with the forward passes.

use super::{storage_entry, texture_entry};
use crate::frame::LightmapFilter;
use crate::render::gbuffer::{ALBEDO_FORMAT, BAKED_FORMAT, DEPTH_FORMAT, NORMAL_MATERIAL_FORMAT};
use crate::render::graph::pass::{FramePlan, Pass, PassContext};
use crate::render::graph::{PassDecl, Resource};
use crate::render::scene_gpu::{Draw, LIGHTMAPPED_VERTEX_STRIDE, SceneGpu, VERTEX_STRIDE};
use crate::render::shader_lib::{ShaderVariant, create_module};

pub const VARIANT: ShaderVariant = ShaderVariant::new("gbuffer/gbuffer.wgsl", &[]);
/// Draws of untextured materials: the albedo comes encoded from the vertex stage.
pub const VARIANT_UNTEXTURED: ShaderVariant =
    ShaderVariant::new("gbuffer/gbuffer.wgsl", &["UNTEXTURED"]);
/// Unlit-by-lightmap instances in a frame with lightmaps: also write baked = 0.
pub const VARIANT_LIGHTMAPS: ShaderVariant =
    ShaderVariant::new("gbuffer/gbuffer.wgsl", &["LIGHTMAPS"]);
/// [`VARIANT_LIGHTMAPS`] for draws of untextured materials.
pub const VARIANT_LIGHTMAPS_UNTEXTURED: ShaderVariant =
    ShaderVariant::new("gbuffer/gbuffer.wgsl", &["LIGHTMAPS", "UNTEXTURED"]);
/// Lightmapped instances, de-indexed: sample the atlas into the baked target.
pub const VARIANT_LIGHTMAPPED: ShaderVariant =
    ShaderVariant::new("gbuffer/gbuffer.wgsl", &["LIGHTMAPS", "LIGHTMAPPED"]);
/// [`VARIANT_LIGHTMAPPED`] with the cubic B-spline filter (`LightmapFilter::Bicubic`).
pub const VARIANT_LIGHTMAPPED_BICUBIC: ShaderVariant = ShaderVariant::new(
    "gbuffer/gbuffer.wgsl",
    &["LIGHTMAPS", "LIGHTMAPPED", "BICUBIC"],
);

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

/// Group 2 of every instance pipeline: the material's base colour texture and sampler.
pub(crate) fn material_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("instance.material"),
        entries: &[
            texture_entry(0, wgpu::TextureSampleType::Float { filterable: true }),
            wgpu::BindGroupLayoutEntry {
                binding: 1,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                count: None,
            },
        ],
    })
}

pub(crate) fn base_color_sampler(device: &wgpu::Device) -> wgpu::Sampler {
    device.create_sampler(&wgpu::SamplerDescriptor {
        label: Some("base colour"),
        address_mode_u: wgpu::AddressMode::Repeat,
        address_mode_v: wgpu::AddressMode::Repeat,
        mag_filter: wgpu::FilterMode::Linear,
        min_filter: wgpu::FilterMode::Linear,
        ..Default::default()
    })
}

/// Per material: the bind group holding its base colour texture (white when untextured).
pub(crate) fn material_groups(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    sampler: &wgpu::Sampler,
    scene: &SceneGpu,
) -> Vec<wgpu::BindGroup> {
    (0..scene.material_count as usize)
        .map(|m| {
            let view = scene
                .material_textures
                .get(m)
                .and_then(|t| t.map(|t| &scene.textures[t]))
                .unwrap_or(&scene.white);
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("instance.material"),
                layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::TextureView(view),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::Sampler(sampler),
                    },
                ],
            })
        })
        .collect()
}

/// An instance pipeline per winding: counter-clockwise front faces, and clockwise for
/// mirrored instances. `fragment` is `None` for a depth-only pipeline.
pub(crate) fn instance_pipelines(
    device: &wgpu::Device,
    variant: &ShaderVariant,
    layouts: &[&wgpu::BindGroupLayout],
    fragment: Option<(&str, &[Option<wgpu::ColorTargetState>])>,
    depth: wgpu::DepthStencilState,
) -> [wgpu::RenderPipeline; 2] {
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

/// [`instance_pipelines`] with another vertex buffer layout.
fn instance_pipelines_with(
    device: &wgpu::Device,
    variant: &ShaderVariant,
    layouts: &[&wgpu::BindGroupLayout],
    fragment: Option<(&str, &[Option<wgpu::ColorTargetState>])>,
    depth: wgpu::DepthStencilState,
    vertex_layout: wgpu::VertexBufferLayout<'_>,
) -> [wgpu::RenderPipeline; 2] {
    let module = create_module(device, variant);
    let layout = super::pipeline_layout(device, variant.path, layouts);
    let pipeline = |front_face| {
        device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(variant.path),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs"),
                compilation_options: Default::default(),
                buffers: &[
                    Some(vertex_layout.clone()),
                    Some(wgpu::VertexBufferLayout {
                        array_stride: size_of::<crate::render::gpu_types::GpuInstance>() as u64,
                        step_mode: wgpu::VertexStepMode::Instance,
                        attributes: &INSTANCE_ATTRIBUTES,
                    }),
                ],
            },
            primitive: wgpu::PrimitiveState {
                cull_mode: Some(wgpu::Face::Back),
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
    [
        pipeline(wgpu::FrontFace::Ccw),
        pipeline(wgpu::FrontFace::Cw),
    ]
}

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
/// per material.
pub(crate) fn draw_instances(
    pass: &mut wgpu::RenderPass<'_>,
    scene: &SceneGpu,
    draws: &[Draw],
    pipelines: &[wgpu::RenderPipeline; 2],
    groups: &[wgpu::BindGroup],
) {
    draw_instances_by_texture(pass, scene, draws, [pipelines, pipelines], groups);
}

/// [`draw_instances`] with `pipelines[0]` for draws of textured materials and
/// `pipelines[1]` for the others.
fn draw_instances_by_texture(
    pass: &mut wgpu::RenderPass<'_>,
    scene: &SceneGpu,
    draws: &[Draw],
    pipelines: [&[wgpu::RenderPipeline; 2]; 2],
    groups: &[wgpu::BindGroup],
) {
    for d in draws {
        let mesh = &scene.meshes[d.mesh as usize];
        if mesh.index_count == 0 {
            continue;
        }
        let untextured = scene
            .material_textures
            .get(d.material as usize)
            .is_none_or(Option::is_none);
        pass.set_pipeline(&pipelines[untextured as usize][d.mirrored as usize]);
        pass.set_bind_group(2, &groups[d.material as usize], &[]);
        pass.set_vertex_buffer(0, mesh.vertices.slice(..));
        pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
        pass.draw_indexed(
            0..mesh.index_count,
            0,
            d.first_instance..d.first_instance + d.instance_count,
        );
    }
}

#[derive(Debug)]
pub struct GBufferPass {
    /// Counter-clockwise front faces, and clockwise for mirrored instances.
    pipelines: [wgpu::RenderPipeline; 2],
    /// The same for draws of untextured materials.
    untextured: [wgpu::RenderPipeline; 2],
    scene_layout: wgpu::BindGroupLayout,
    material_layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    scene_group: Option<(u64, wgpu::BindGroup)>,
    /// Per material: the bind group holding its base colour texture.
    material_groups: Option<(u64, Vec<wgpu::BindGroup>)>,
    /// Frames with lightmaps: the pipelines and bind groups of the baked target.
    lightmaps: Option<LightmapPipelines>,
    view_layout: wgpu::BindGroupLayout,
}

/// The lightmapped-instance pipelines of `variant`: three targets, the 40-byte
/// de-indexed vertex layout, the atlas at group 3.
fn lightmapped_pipelines(
    device: &wgpu::Device,
    variant: &ShaderVariant,
    layouts: [&wgpu::BindGroupLayout; 4],
) -> [wgpu::RenderPipeline; 2] {
    let targets = [
        Some(ALBEDO_FORMAT.into()),
        Some(NORMAL_MATERIAL_FORMAT.into()),
        Some(BAKED_FORMAT.into()),
    ];
    instance_pipelines_with(
        device,
        variant,
        &layouts,
        Some(("fs", &targets)),
        depth_state(wgpu::CompareFunction::Greater, true),
        wgpu::VertexBufferLayout {
            array_stride: LIGHTMAPPED_VERTEX_STRIDE,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x2, 3 => Float32x2],
        },
    )
}

#[derive(Debug)]
struct LightmapPipelines {
    /// Instances without a lightmap (they write baked = 0), textured and untextured.
    unbaked: [wgpu::RenderPipeline; 2],
    unbaked_untextured: [wgpu::RenderPipeline; 2],
    /// Lightmapped instances, drawn de-indexed from `SceneGpu::lightmap_vertices`:
    /// bilinear, and (built on first use) bicubic.
    baked: [wgpu::RenderPipeline; 2],
    baked_bicubic: Option<[wgpu::RenderPipeline; 2]>,
    atlas_layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    /// Per atlas, keyed by `SceneGpu::lightmaps_version`.
    atlas_groups: Option<(u64, Vec<wgpu::BindGroup>)>,
}

impl GBufferPass {
    pub fn new(device: &wgpu::Device, view_layout: &wgpu::BindGroupLayout) -> GBufferPass {
        let vf = wgpu::ShaderStages::VERTEX_FRAGMENT;
        let scene_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("gbuffer.scene"),
            entries: &[storage_entry(0, vf), storage_entry(1, vf)],
        });
        let material_layout = material_layout(device);
        let build = |variant| {
            instance_pipelines(
                device,
                variant,
                &[view_layout, &scene_layout, &material_layout],
                Some((
                    "fs",
                    &[
                        Some(ALBEDO_FORMAT.into()),
                        Some(NORMAL_MATERIAL_FORMAT.into()),
                    ],
                )),
                depth_state(wgpu::CompareFunction::Greater, true),
            )
        };
        let pipelines = build(&VARIANT);
        let untextured = build(&VARIANT_UNTEXTURED);
        GBufferPass {
            pipelines,
            untextured,
            scene_layout,
            material_layout,
            sampler: base_color_sampler(device),
            scene_group: None,
            material_groups: None,
            lightmaps: None,
            view_layout: view_layout.clone(),
        }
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
            let targets = [
                Some(ALBEDO_FORMAT.into()),
                Some(NORMAL_MATERIAL_FORMAT.into()),
                Some(BAKED_FORMAT.into()),
            ];
            let depth = depth_state(wgpu::CompareFunction::Greater, true);
            let unbaked_with = |variant| {
                instance_pipelines(
                    device,
                    variant,
                    &[&self.view_layout, &self.scene_layout, &self.material_layout],
                    Some(("fs", &targets)),
                    depth.clone(),
                )
            };
            let unbaked = unbaked_with(&VARIANT_LIGHTMAPS);
            let unbaked_untextured = unbaked_with(&VARIANT_LIGHTMAPS_UNTEXTURED);
            let baked = lightmapped_pipelines(
                device,
                &VARIANT_LIGHTMAPPED,
                [
                    &self.view_layout,
                    &self.scene_layout,
                    &self.material_layout,
                    &atlas_layout,
                ],
            );
            // Bilinear between texel centres, clamped at the border: `bake::bilinear`.
            let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
                label: Some("lightmap"),
                mag_filter: wgpu::FilterMode::Linear,
                min_filter: wgpu::FilterMode::Linear,
                ..Default::default()
            });
            LightmapPipelines {
                unbaked,
                unbaked_untextured,
                baked,
                baked_bicubic: None,
                atlas_layout,
                sampler,
                atlas_groups: None,
            }
        });
        if scene.lightmap_filter == LightmapFilter::Bicubic && lm.baked_bicubic.is_none() {
            lm.baked_bicubic = Some(lightmapped_pipelines(
                device,
                &VARIANT_LIGHTMAPPED_BICUBIC,
                [
                    &self.view_layout,
                    &self.scene_layout,
                    &self.material_layout,
                    &lm.atlas_layout,
                ],
            ));
        }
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
        let timestamps = cx.timer.pass_writes("gbuffer");
        self.prepare(cx.device, cx.scene);
        let baked_target = cx.targets.baked.as_ref();
        if baked_target.is_some() {
            self.prepare_lightmaps(cx.device, cx.scene);
        }
        let clear = |view| {
            Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                    store: wgpu::StoreOp::Store,
                },
            })
        };
        let mut attachments = vec![
            clear(&cx.targets.albedo.view),
            clear(&cx.targets.normal_material.view),
        ];
        if let Some(t) = baked_target {
            attachments.push(clear(&t.view));
        }
        let mut pass = cx.encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("gbuffer"),
            color_attachments: &attachments,
            depth_stencil_attachment: Some(super::cleared_depth(&cx.targets.depth.view)),
            timestamp_writes: timestamps,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_bind_group(0, cx.view_group, &[]);
        pass.set_bind_group(1, &self.scene_group.as_ref().expect("prepared").1, &[]);
        pass.set_vertex_buffer(INSTANCE_VERTEX_BUFFER, cx.scene.instances.buffer.slice(..));
        let groups = &self.material_groups.as_ref().expect("prepared").1;
        let Some(lm) = baked_target.and(self.lightmaps.as_ref()) else {
            let pipelines = [&self.pipelines, &self.untextured];
            draw_instances_by_texture(&mut pass, cx.scene, &cx.scene.draws, pipelines, groups);
            return;
        };
        let pipelines = [&lm.unbaked, &lm.unbaked_untextured];
        draw_instances_by_texture(&mut pass, cx.scene, &cx.scene.draws, pipelines, groups);
        let (Some(vertices), Some((_, atlas_groups))) =
            (&cx.scene.lightmap_vertices, &lm.atlas_groups)
        else {
            return;
        };
        pass.set_vertex_buffer(0, vertices.slice(..));
        let baked = match (cx.scene.lightmap_filter, &lm.baked_bicubic) {
            (LightmapFilter::Bicubic, Some(p)) => p,
            _ => &lm.baked,
        };
        for d in &cx.scene.lightmap_draws {
            let Some(atlas) = atlas_groups.get(d.atlas as usize) else {
                continue;
            };
            pass.set_pipeline(&baked[d.mirrored as usize]);
            pass.set_bind_group(2, &groups[d.material as usize], &[]);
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
