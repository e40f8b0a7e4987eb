//! Deferred lighting by light volumes: a full-screen base pass (emissive, ambient and
//! the unbounded directional lights), then every bounded light's bounding sphere drawn
//! as an instanced mesh that circumscribes it, shading that light per covered pixel
//! with additive blending.
//!
//! A volume the camera is outside of (and that stays clear of the near plane) draws its
//! front faces, kept where they are nearer than the scene (reverse-Z `GreaterEqual`).
//! Any other volume draws its back faces, kept where they lie behind the scene
//! (`LessEqual`), so a camera inside a light still lights everything. The depth buffer
//! is attached read-only (`depth_ops: None`) while the fragment shader also reads it as
//! a texture; wgpu 30 allows that, both being read-only uses, so no copy is needed.
//!
//! Where the adapter blends `Rgba32Float` the passes add into an f32
//! [`Accumulation`] target, resolved into HDR once.

use super::accumulate::{ACCUMULATION_FORMAT, Accumulation};
use super::{Variants, begin_overwrite, deferred_bindings, deferred_entries, storage_entry};
use crate::frame::FrameData;
use crate::frame::LightingMethod;
use crate::render::gbuffer::DEPTH_FORMAT;
use crate::render::graph::pass::{FramePlan, Pass, PassContext};
use crate::render::graph::{PassDecl, Resource};
use crate::render::scene_gpu::GrowableBuffer;
use crate::render::shader_lib::{ShaderVariant, create_module};
use crate::render::targets::HDR_FORMAT;
use glam::Vec3;
use wgpu::util::DeviceExt;

pub const PATH: &str = "lighting/volumes.wgsl";

/// A unit icosphere (one subdivision, 80 faces) scaled so that every face lies outside
/// the unit sphere, with a small margin for rounding: vertices and CCW-outward indices.
pub fn circumscribing_icosphere() -> (Vec<Vec3>, Vec<u32>, f32) {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let mut v: Vec<Vec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| Vec3::new(x, y, z).normalize())
    .collect();
    // The icosahedron's faces: pairs of vertices closer than the edge length.
    let edge = v[0].distance(v[1]) * 1.01;
    let mut faces = Vec::new();
    for a in 0..12 {
        for b in a + 1..12 {
            for c in b + 1..12 {
                if v[a].distance(v[b]) < edge
                    && v[b].distance(v[c]) < edge
                    && v[a].distance(v[c]) < edge
                {
                    faces.push([a as u32, b as u32, c as u32]);
                }
            }
        }
    }
    // One subdivision: split each edge at its (normalised) midpoint.
    let mut mid = std::collections::HashMap::new();
    let mut split = |a: u32, b: u32, v: &mut Vec<Vec3>| -> u32 {
        *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
            v.push(((v[a as usize] + v[b as usize]) * 0.5).normalize());
            v.len() as u32 - 1
        })
    };
    let mut tris = Vec::new();
    for [a, b, c] in faces {
        let (ab, bc, ca) = (
            split(a, b, &mut v),
            split(b, c, &mut v),
            split(c, a, &mut v),
        );
        tris.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
    }
    // Wind every face counter-clockwise seen from outside; find the nearest face plane.
    let mut inner = f32::MAX;
    let mut indices = Vec::with_capacity(tris.len() * 3);
    for [a, b, c] in tris {
        let (pa, pb, pc) = (v[a as usize], v[b as usize], v[c as usize]);
        let n = (pb - pa).cross(pc - pa).normalize();
        let d = n.dot(pa);
        inner = inner.min(d.abs());
        if d >= 0.0 {
            indices.extend([a, b, c]);
        } else {
            indices.extend([a, c, b]);
        }
    }
    let scale = 1.0 / inner * 1.001;
    let vertices: Vec<Vec3> = v.iter().map(|p| *p * scale).collect();
    (vertices, indices, scale)
}

/// The light-index table the shaders read: `[n, unbounded…, outside…, inside…]`, and
/// the instance ranges of the outside and inside volumes in it.
pub fn partition(frame: &FrameData, mesh_scale: f32) -> (Vec<u32>, [std::ops::Range<u32>; 2]) {
    let cam = frame.view.position();
    let v = &frame.view;
    // Farthest point of the near-plane rectangle from the camera.
    let (px, py) = (v.clip_from_view.x_axis.x, v.clip_from_view.y_axis.y);
    let near_reach = v.near * (1.0 + 1.0 / (px * px) + 1.0 / (py * py)).sqrt() * 1.01;
    let (mut unbounded, mut outside, mut inside) = (Vec::new(), Vec::new(), Vec::new());
    for (i, l) in frame.lights.iter().enumerate() {
        match l.bounding_sphere() {
            Some((c, r)) if r.is_finite() && r < 1e30 => {
                // The mesh reaches at most r * mesh_scale from the centre.
                if c.distance(cam) > r * mesh_scale * 1.001 + near_reach {
                    outside.push(i as u32);
                } else {
                    inside.push(i as u32);
                }
            }
            _ => unbounded.push(i as u32),
        }
    }
    let mut table = Vec::with_capacity(1 + frame.lights.len());
    table.push(unbounded.len() as u32);
    table.extend(&unbounded);
    let o = table.len() as u32;
    table.extend(&outside);
    let i = table.len() as u32;
    table.extend(&inside);
    let end = table.len() as u32;
    (table, [o..i, i..end])
}

#[derive(Debug)]
struct Pipelines {
    base: wgpu::RenderPipeline,
    /// Front faces with `GreaterEqual`, back faces with `LessEqual`.
    volumes: [wgpu::RenderPipeline; 2],
}

#[derive(Debug)]
pub struct VolumesPass {
    layout: wgpu::BindGroupLayout,
    view_layout: wgpu::BindGroupLayout,
    pipelines: Variants<Pipelines>,
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    index_count: u32,
    mesh_scale: f32,
    table: GrowableBuffer,
    group: Option<((u64, u64), wgpu::BindGroup)>,
    /// `Some` where the adapter blends `Rgba32Float`.
    resolve: Option<Accumulation>,
}

impl VolumesPass {
    pub fn new(
        device: &wgpu::Device,
        view_layout: &wgpu::BindGroupLayout,
        float32_blendable: bool,
    ) -> VolumesPass {
        let mut entries = deferred_entries(wgpu::ShaderStages::FRAGMENT);
        // The vertex stage places each volume from the light table.
        entries[4].visibility = wgpu::ShaderStages::VERTEX_FRAGMENT;
        entries.push(storage_entry(6, wgpu::ShaderStages::VERTEX_FRAGMENT));
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("volumes"),
            entries: &entries,
        });
        let (v, i, mesh_scale) = circumscribing_icosphere();
        let vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("light volume vertices"),
            contents: bytemuck::cast_slice(&v.iter().map(|p| p.to_array()).collect::<Vec<_>>()),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let indices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("light volume indices"),
            contents: bytemuck::cast_slice(&i),
            usage: wgpu::BufferUsages::INDEX,
        });
        VolumesPass {
            layout,
            view_layout: view_layout.clone(),
            pipelines: Variants::default(),
            vertices,
            indices,
            index_count: i.len() as u32,
            mesh_scale,
            table: GrowableBuffer::new(device, "volume lights", wgpu::BufferUsages::STORAGE),
            group: None,
            resolve: Accumulation::new(
                device,
                view_layout,
                float32_blendable,
                "volumes.accumulation",
            ),
        }
    }

    /// Whether the volumes accumulate in f32 and a resolve pass runs.
    pub fn resolves(&self) -> bool {
        self.resolve.is_some()
    }

    fn build(
        device: &wgpu::Device,
        view_layout: &wgpu::BindGroupLayout,
        group_layout: &wgpu::BindGroupLayout,
        format: wgpu::TextureFormat,
        flags: &'static [&'static str],
    ) -> Pipelines {
        let variant = ShaderVariant::new(PATH, flags);
        let module = create_module(device, &variant);
        let layout = super::pipeline_layout(device, PATH, &[view_layout, group_layout]);
        let pipeline = |vs: &str,
                        fs: &str,
                        buffers: &[Option<wgpu::VertexBufferLayout>],
                        primitive,
                        depth: Option<wgpu::DepthStencilState>,
                        blend: Option<wgpu::BlendState>| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(PATH),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some(vs),
                    compilation_options: Default::default(),
                    buffers,
                },
                primitive,
                depth_stencil: depth,
                multisample: wgpu::MultisampleState::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some(fs),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format,
                        blend,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let add = wgpu::BlendComponent {
            src_factor: wgpu::BlendFactor::One,
            dst_factor: wgpu::BlendFactor::One,
            operation: wgpu::BlendOperation::Add,
        };
        let volume = |cull, compare| {
            pipeline(
                "volume_vs",
                "volume_fs",
                &[Some(wgpu::VertexBufferLayout {
                    array_stride: 12,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &wgpu::vertex_attr_array![0 => Float32x3],
                })],
                wgpu::PrimitiveState {
                    cull_mode: Some(cull),
                    ..Default::default()
                },
                Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(false),
                    depth_compare: Some(compare),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                Some(wgpu::BlendState {
                    color: add,
                    alpha: add,
                }),
            )
        };
        Pipelines {
            base: pipeline(
                "fullscreen_vs",
                "base_fs",
                &[],
                wgpu::PrimitiveState::default(),
                None,
                None,
            ),
            volumes: [
                volume(wgpu::Face::Back, wgpu::CompareFunction::GreaterEqual),
                volume(wgpu::Face::Front, wgpu::CompareFunction::LessEqual),
            ],
        }
    }

    /// Shades into the HDR target; returns the timestamp slots of the base, volume and
    /// resolve passes, and the bytes uploaded.
    #[allow(clippy::too_many_arguments)]
    fn run(&mut self, cx: &mut PassContext<'_>) -> u64 {
        let (table, ranges) = partition(cx.plan.frame, self.mesh_scale);
        let grew = self
            .table
            .write(cx.device, cx.queue, bytemuck::cast_slice(&table));
        let key = (cx.scene.bindings_version, cx.targets.id);
        if grew || self.group.as_ref().map(|g| g.0) != Some(key) {
            let mut entries = deferred_bindings(cx.targets, cx.scene, cx.counters);
            entries.push(wgpu::BindGroupEntry {
                binding: 6,
                resource: self.table.buffer.as_entire_binding(),
            });
            let group = cx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("volumes"),
                layout: &self.layout,
                entries: &entries,
            });
            self.group = Some((key, group));
        }
        let (accumulation, format) = match &mut self.resolve {
            Some(r) => (
                r.view(cx.device, cx.targets, cx.targets.id),
                ACCUMULATION_FORMAT,
            ),
            None => (&cx.targets.hdr().view, HDR_FORMAT),
        };
        let (view_layout, layout) = (&self.view_layout, &self.layout);
        let p = self.pipelines.get(cx.plan.flags, |f| {
            Self::build(cx.device, view_layout, layout, format, f)
        });
        let group = &self.group.as_ref().expect("just built").1;
        let ts = cx.timer.pass_writes("volume_base");
        {
            let mut pass = begin_overwrite(cx.encoder, "volume_base", accumulation, None, ts);
            pass.set_pipeline(&p.base);
            pass.set_bind_group(0, cx.view_group, &[]);
            pass.set_bind_group(1, group, &[]);
            pass.draw(0..3, 0..1);
        }
        let ts = cx.timer.pass_writes("volume_lights");
        let mut pass = cx.encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("volume_lights"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: accumulation,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Load,
                    store: wgpu::StoreOp::Store,
                },
            })],
            // Read-only: tested against and sampled in the same pass.
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &cx.targets.depth.view,
                depth_ops: None,
                stencil_ops: None,
            }),
            timestamp_writes: ts,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_bind_group(0, cx.view_group, &[]);
        pass.set_bind_group(1, group, &[]);
        pass.set_vertex_buffer(0, self.vertices.slice(..));
        pass.set_index_buffer(self.indices.slice(..), wgpu::IndexFormat::Uint32);
        for (pipeline, range) in p.volumes.iter().zip(ranges) {
            if !range.is_empty() {
                pass.set_pipeline(pipeline);
                pass.draw_indexed(0..self.index_count, 0, range);
            }
        }
        drop(pass);
        if let Some(r) = &self.resolve {
            let ts = cx.timer.pass_writes("volume_resolve");
            r.resolve(
                cx.encoder,
                "volume_resolve",
                cx.view_group,
                &cx.targets.hdr().view,
                ts,
            );
        }
        table.len() as u64 * 4
    }
}

impl Pass for VolumesPass {
    fn name(&self) -> &'static str {
        "volumes"
    }

    fn declare(&self, plan: &FramePlan<'_>) -> PassDecl {
        plan.deferred_reads()
            .writes([Resource::HDR])
            .subpass("volume_base")
            .subpass("volume_lights")
            .subpass_unless("volume_resolve", plan.no_resolve())
            .skip_if(plan.method_skip(LightingMethod::DeferredVolumes))
    }

    fn record(&mut self, cx: &mut PassContext<'_>) {
        cx.stats.upload_bytes += self.run(cx);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn icosphere_faces_lie_outside_the_unit_sphere_and_face_outwards() {
        let (v, idx, scale) = circumscribing_icosphere();
        assert_eq!(idx.len(), 80 * 3);
        assert!(scale > 1.0 && scale < 1.2, "{scale}");
        for t in idx.chunks(3) {
            let [a, b, c] = [0, 1, 2].map(|k| v[t[k] as usize]);
            let n = (b - a).cross(c - a).normalize();
            // Counter-clockwise from outside, and the face plane clear of the sphere.
            assert!(n.dot(a) >= 1.0, "{}", n.dot(a));
        }
    }
}
