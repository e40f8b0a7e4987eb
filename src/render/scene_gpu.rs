//! GPU copies of a frame's assets, instances and lights, uploaded only when they change.

use super::gbuffer::MAX_MATERIALS;
use super::gpu_types::{GpuInstance, GpuMaterial, light_table};
use super::stats::IgnoredLightmap;
use super::textures::{GpuTexture, MAX_TEXTURE_SIZE, SamplerCache};
use crate::frame::FrameData;
use crate::scene::Assets;
use std::sync::Arc;
use wgpu::util::DeviceExt;

/// Vertex layout: position, normal, uv (32 bytes).
pub const VERTEX_STRIDE: u64 = 32;

/// Vertex buffer 2 of textured draws: MikkTSpace tangent (zero where the mesh has
/// none), UV set 1 (set 0 where the mesh has none) (24 bytes).
pub const SURFACE_VERTEX_STRIDE: u64 = 24;

#[derive(Debug)]
pub struct GpuMesh {
    pub vertices: wgpu::Buffer,
    /// [`SURFACE_VERTEX_STRIDE`] per vertex.
    pub surface: wgpu::Buffer,
    pub indices: wgpu::Buffer,
    pub index_count: u32,
    /// Per level of detail (0: the full mesh): its range of `indices` (first, count).
    pub lods: Vec<(u32, u32)>,
    /// Per level: the simplifier's object-space error (0 for level 0).
    pub lod_errors: Vec<f32>,
}

/// A run of visible instances sharing mesh and material: one instanced draw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Draw {
    /// The transform mirrors (negative determinant), so the winding is reversed.
    pub mirrored: bool,
    pub mesh: u32,
    /// Level of detail of the mesh (0: full detail; `GpuMesh::lods`).
    pub lod: u32,
    pub material: u32,
    pub first_instance: u32,
    pub instance_count: u32,
}

/// Vertex layout of lightmapped instances, drawn de-indexed: position, normal, uv, atlas
/// uv of the triangle corner (40 bytes).
pub const LIGHTMAPPED_VERTEX_STRIDE: u64 = 40;

/// One lightmapped instance: a non-instanced draw of its own corners in
/// [`SceneGpu::lightmap_vertices`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightmapDraw {
    pub mirrored: bool,
    pub material: u32,
    /// Slot in the instance buffer.
    pub instance: u32,
    pub first_vertex: u32,
    pub vertex_count: u32,
    /// Index into [`SceneGpu::lightmap_atlases`].
    pub atlas: u32,
}

/// IEEE half-precision bits of `x`, rounded to nearest even (the lightmap atlases are
/// uploaded as `Rgba16Float`, which filters on every adapter).
pub fn f16_bits(x: f32) -> u16 {
    let sign = ((x.to_bits() >> 16) & 0x8000) as u16;
    let a = x.abs();
    if a.is_nan() {
        return sign | 0x7e00;
    }
    if a >= 65520.0 {
        return sign | 0x7c00;
    }
    if a < 6.103_515_6e-5 {
        // Subnormal: multiples of 2^-24.
        return sign | (a * 16_777_216.0).round() as u16;
    }
    let b = a.to_bits();
    let exp = ((b >> 23) as i32 - 127 + 15) as u32;
    let mant = b & 0x7f_ffff;
    let mut h = (exp << 10) | (mant >> 13);
    let rest = mant & 0x1fff;
    if rest > 0x1000 || (rest == 0x1000 && h & 1 == 1) {
        h += 1;
    }
    sign | h as u16
}

/// A storage buffer that grows by doubling and is rewritten only when asked.
#[derive(Debug)]
pub struct GrowableBuffer {
    pub buffer: wgpu::Buffer,
    label: &'static str,
    usage: wgpu::BufferUsages,
}

impl GrowableBuffer {
    pub fn new(device: &wgpu::Device, label: &'static str, usage: wgpu::BufferUsages) -> Self {
        let usage = usage | wgpu::BufferUsages::COPY_DST;
        GrowableBuffer {
            buffer: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: 256,
                usage,
                mapped_at_creation: false,
            }),
            label,
            usage,
        }
    }

    /// Writes `data`; returns true when the buffer was reallocated (bind groups must be rebuilt).
    pub fn write(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, data: &[u8]) -> bool {
        let mut grew = false;
        if data.len() as u64 > self.buffer.size() {
            let size = (data.len() as u64).next_power_of_two();
            self.buffer = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(self.label),
                size,
                usage: self.usage,
                mapped_at_creation: false,
            });
            grew = true;
        }
        queue.write_buffer(&self.buffer, 0, data);
        grew
    }
}

/// Everything of the scene that lives on the GPU.
#[derive(Debug)]
pub struct SceneGpu {
    pub meshes: Vec<GpuMesh>,
    pub materials: GrowableBuffer,
    pub material_count: u32,
    /// One per `Assets::textures` entry.
    pub textures: Vec<GpuTexture>,
    pub white: wgpu::TextureView,
    /// Per material: how its draws are pipelined.
    pub material_kinds: Vec<MaterialKind>,
    /// Which [`kind_index`](super::passes::kind_index) values the materials use (the
    /// first always: draws of missing materials).
    pub kinds_used: [bool; 3],
    /// Per material: its five texture slots (base colour, metallic-roughness, normal,
    /// occlusion, emissive) as (view, sampler) indices, `None` where unbound.
    pub material_slots: Vec<[Option<(usize, bool, crate::scene::Sampler)>; 5]>,
    /// Every material's `MaterialMaps`, [`MATERIAL_MAPS_STRIDE`] bytes apart.
    pub material_maps: Option<wgpu::Buffer>,
    pub samplers: SamplerCache,
    /// GPU bytes of the material textures (mips included) and the time their upload took.
    pub texture_bytes: u64,
    pub texture_upload_ms: f64,
    /// Textures that were reduced or replaced at upload, and why.
    pub texture_notes: Vec<String>,
    pub instances: GrowableBuffer,
    pub lights: GrowableBuffer,
    /// The shading fields (the first 64 bytes) of the first
    /// [`LIGHT_UBO_CAPACITY`](super::passes::LIGHT_UBO_CAPACITY) lights, as a uniform
    /// buffer: what `LIGHT_UBO` shader variants read.
    pub light_ubo: wgpu::Buffer,
    pub light_count: u32,
    /// Draws of the instances that are not lightmapped (all of them without lightmaps).
    pub draws: Vec<Draw>,
    /// Per slot of the instance buffer: the frame's instance index.
    pub slot_instances: Vec<u32>,
    /// The instance buffer's contents.
    pub gpu_instances: Vec<GpuInstance>,
    /// The G-buffer's draws of this view: `draws` at their chosen levels of detail,
    /// indexing `gbuffer_instances` when
    /// `gbuffer_reduced` (else `draws` over `instances`).
    pub gbuffer_draws: Vec<Draw>,
    pub gbuffer_instances: GrowableBuffer,
    pub gbuffer_reduced: bool,
    /// Bumped when `gbuffer_instances` is reallocated.
    pub gbuffer_instances_version: u64,
    /// Per frame instance: the level of detail this view draws it at (0 when not
    /// drawn or levels are off), for the forward passes' own tables; `levels_version`
    /// is bumped when it changes.
    pub instance_levels: Vec<u8>,
    pub levels_version: u64,
    /// This view's indirect draws and occlusion test, when it culls; the G-buffer pass
    /// then draws them instead of `gbuffer_draws`.
    pub occlusion: Option<super::geometry::OcclusionFrame>,
    /// Draws of the lightmapped visible instances; empty without lightmaps.
    pub lightmap_draws: Vec<LightmapDraw>,
    /// Lightmap entries of this frame's instances that could not be used, and why.
    pub lightmaps_ignored: Vec<IgnoredLightmap>,
    /// De-indexed corners of every lightmapped instance ([`LIGHTMAPPED_VERTEX_STRIDE`]).
    pub lightmap_vertices: Option<wgpu::Buffer>,
    /// The frame's lightmap atlases (`Rgba16Float` irradiance).
    pub lightmap_atlases: Vec<wgpu::TextureView>,
    /// How the G-buffer filters the atlases.
    pub lightmap_filter: crate::frame::LightmapFilter,
    /// Bumped when `lightmap_atlases` change.
    pub lightmaps_version: u64,
    lightmap_generation: Option<u64>,
    /// Which instances `lightmap_vertices` holds (instance, mesh, entry) under which
    /// lightmaps and asset store, and each one's (first vertex, count, atlas).
    #[allow(clippy::type_complexity)]
    lightmap_layout: Option<(
        (Option<u64>, usize, Vec<(usize, u32, u32)>),
        Vec<(usize, (u32, u32, u32))>,
    )>,
    /// Bumped whenever a buffer is reallocated or materials/textures change.
    pub bindings_version: u64,
    assets: Option<Arc<Assets>>,
    instance_key: Option<(u64, usize, usize, Option<u64>)>,
    light_key: Option<(u64, [u32; 3])>,
}

/// Offset between materials in [`SceneGpu::material_maps`] (the uniform alignment).
pub const MATERIAL_MAPS_STRIDE: u64 = 256;

/// How a material's draws are pipelined.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct MaterialKind {
    /// It samples textures (or tests alpha): the `MAPS` shader variants.
    pub maps: bool,
    /// Fragments below its alpha cutoff are discarded (`ALPHA_MASK`).
    pub masked: bool,
    /// Both faces drawn (no culling).
    pub double_sided: bool,
    /// `alphaMode: BLEND`: drawn by the transparency pass only, never into the
    /// G-buffer or a shadow map.
    pub blended: bool,
}

impl MaterialKind {
    pub fn of(m: &crate::scene::Material) -> MaterialKind {
        let masked = m.alpha_cutoff().is_some();
        let blended = m.is_blended();
        MaterialKind {
            maps: m.is_textured() || masked,
            masked,
            double_sided: m.double_sided,
            blended,
        }
    }
}

/// Bytes per light in [`SceneGpu::light_ubo`]: `ShadeLight` in `common/lights.wgsl`.
pub const LIGHT_UBO_STRIDE: usize = 64;

impl SceneGpu {
    /// The material table's first [`MAX_MATERIALS`] entries (`MATERIAL_CAPACITY` in
    /// `common/material.wgsl`), as the deferred
    /// passes bind them (a uniform array of that length).
    pub fn material_uniform_binding(&self) -> wgpu::BindingResource<'_> {
        wgpu::BindingResource::Buffer(wgpu::BufferBinding {
            buffer: &self.materials.buffer,
            offset: 0,
            size: wgpu::BufferSize::new((MAX_MATERIALS * size_of::<GpuMaterial>()) as u64),
        })
    }

    pub fn new(device: &wgpu::Device, queue: &wgpu::Queue) -> SceneGpu {
        let white = device
            .create_texture_with_data(
                queue,
                &wgpu::TextureDescriptor {
                    label: Some("white"),
                    size: wgpu::Extent3d {
                        width: 1,
                        height: 1,
                        depth_or_array_layers: 1,
                    },
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format: wgpu::TextureFormat::Rgba8UnormSrgb,
                    usage: wgpu::TextureUsages::TEXTURE_BINDING,
                    view_formats: &[],
                },
                wgpu::util::TextureDataOrder::LayerMajor,
                &[255; 4],
            )
            .create_view(&Default::default());
        let storage = wgpu::BufferUsages::STORAGE;
        SceneGpu {
            meshes: Vec::new(),
            materials: GrowableBuffer::new(
                device,
                "materials",
                storage | wgpu::BufferUsages::UNIFORM,
            ),
            material_count: 0,
            textures: Vec::new(),
            white,
            material_kinds: Vec::new(),
            kinds_used: [true, false, false],
            material_slots: Vec::new(),
            material_maps: None,
            samplers: SamplerCache::default(),
            texture_bytes: 0,
            texture_upload_ms: 0.0,
            texture_notes: Vec::new(),
            instances: GrowableBuffer::new(
                device,
                "instances",
                storage | wgpu::BufferUsages::VERTEX,
            ),
            lights: GrowableBuffer::new(device, "lights", storage),
            light_ubo: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("light table (uniform)"),
                // Every uniform window (`LIGHT_WINDOWS`); bindings see one window each.
                size: (super::passes::LIGHT_WINDOWS_MAX
                    * super::passes::LIGHT_UBO_CAPACITY
                    * LIGHT_UBO_STRIDE) as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            light_count: 0,
            draws: Vec::new(),
            slot_instances: Vec::new(),
            gpu_instances: Vec::new(),
            gbuffer_draws: Vec::new(),
            gbuffer_instances: GrowableBuffer::new(
                device,
                "gbuffer instances",
                storage | wgpu::BufferUsages::VERTEX,
            ),
            gbuffer_reduced: false,
            gbuffer_instances_version: 0,
            instance_levels: Vec::new(),
            levels_version: 0,
            occlusion: None,
            lightmap_draws: Vec::new(),
            lightmaps_ignored: Vec::new(),
            lightmap_vertices: None,
            lightmap_atlases: Vec::new(),
            lightmaps_version: 0,
            lightmap_generation: None,
            lightmap_layout: None,
            lightmap_filter: Default::default(),
            bindings_version: 0,
            assets: None,
            instance_key: None,
            light_key: None,
        }
    }

    /// What the frame stats report as `material_warnings`: textures reduced or replaced
    /// at upload.
    pub fn material_warnings(&self) -> Vec<String> {
        self.texture_notes.clone()
    }

    /// Instances drawn with their lightmap since the last [`SceneGpu::sync`].
    pub fn lightmapped_instances(&self) -> u32 {
        self.lightmap_layout
            .as_ref()
            .map_or(0, |l| l.1.len() as u32)
    }

    /// Uploads what changed since the last frame; returns the bytes written.
    pub fn sync(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, frame: &FrameData) -> u64 {
        let mut bytes = 0u64;
        let same_store = self
            .assets
            .as_ref()
            .is_some_and(|a| Arc::ptr_eq(a, &frame.assets));
        if !same_store {
            let prev = self.assets.as_deref();
            // An append-only store that grew keeps its uploaded prefix; anything else starts over.
            // (Checked entry by entry: a different scene with more entries is not a
            // continuation of this one.)
            let keeps_prefix = prev.is_some_and(|p| {
                let next = &frame.assets;
                p.meshes.len() <= next.meshes.len()
                    && p.textures.len() <= next.textures.len()
                    && p.meshes.iter().zip(&next.meshes).all(|(a, b)| {
                        a.name == b.name
                            && a.indices.len() == b.indices.len()
                            && a.positions.first() == b.positions.first()
                            && a.positions.len() == b.positions.len()
                    })
                    && p.textures.iter().zip(&next.textures).all(|(a, b)| {
                        (a.name.as_str(), a.width, a.height) == (b.name.as_str(), b.width, b.height)
                            && a.rgba8.len() == b.rgba8.len()
                            && a.rgba8
                                .iter()
                                .step_by(4099)
                                .eq(b.rgba8.iter().step_by(4099))
                    })
            });
            if !keeps_prefix {
                self.meshes.clear();
                self.textures.clear();
                self.texture_bytes = 0;
                self.texture_upload_ms = 0.0;
                self.texture_notes.clear();
            }
            for mesh in &frame.assets.meshes[self.meshes.len()..] {
                let mut v = Vec::with_capacity(mesh.positions.len() * 8);
                for i in 0..mesh.positions.len() {
                    v.extend_from_slice(&mesh.positions[i]);
                    v.extend_from_slice(&mesh.normals[i]);
                    v.extend_from_slice(&mesh.uvs[i]);
                }
                let vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("mesh vertices"),
                    contents: bytemuck::cast_slice(&v),
                    usage: wgpu::BufferUsages::VERTEX,
                });
                // The levels of detail follow the full mesh in one index buffer.
                let mut lods = vec![(0u32, mesh.indices.len() as u32)];
                let mut lod_errors = vec![0.0f32];
                let mut all = mesh.indices.clone();
                let n = mesh.positions.len();
                for l in &mesh.lods {
                    if l.indices.is_empty()
                        || !l.indices.len().is_multiple_of(3)
                        || l.indices.iter().any(|&k| k as usize >= n)
                        || !l.error.is_finite()
                    {
                        break;
                    }
                    lods.push((all.len() as u32, l.indices.len() as u32));
                    lod_errors.push(l.error.max(*lod_errors.last().expect("level 0")));
                    all.extend_from_slice(&l.indices);
                }
                let idx: &[u32] = if all.is_empty() { &[0, 0, 0] } else { &all };
                let indices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("mesh indices"),
                    contents: bytemuck::cast_slice(idx),
                    usage: wgpu::BufferUsages::INDEX,
                });
                let mut sv: Vec<f32> = Vec::with_capacity(mesh.positions.len() * 6);
                for i in 0..mesh.positions.len() {
                    let t = mesh
                        .tangents
                        .as_ref()
                        .and_then(|t| t.get(i))
                        .copied()
                        .unwrap_or([0.0; 4]);
                    let uv1 = mesh
                        .uv1
                        .as_ref()
                        .and_then(|u| u.get(i))
                        .copied()
                        .unwrap_or(mesh.uvs[i]);
                    sv.extend_from_slice(&t);
                    sv.extend_from_slice(&uv1);
                }
                if sv.is_empty() {
                    sv.resize(6, 0.0);
                }
                let surface = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("mesh tangents and uv1"),
                    contents: bytemuck::cast_slice(&sv),
                    usage: wgpu::BufferUsages::VERTEX,
                });
                bytes += (v.len() * 4 + sv.len() * 4 + idx.len() * 4) as u64;
                self.meshes.push(GpuMesh {
                    vertices,
                    surface,
                    indices,
                    index_count: mesh.indices.len() as u32,
                    lods,
                    lod_errors,
                });
            }
            let colour = super::textures::colour_uses(&frame.assets);
            let started = std::time::Instant::now();
            let max_size = MAX_TEXTURE_SIZE.min(device.limits().max_texture_dimension_2d);
            for (i, tex) in frame
                .assets
                .textures
                .iter()
                .enumerate()
                .skip(self.textures.len())
            {
                let (t, note) = super::textures::upload(device, queue, tex, colour[i], max_size);
                bytes += t.bytes;
                self.texture_bytes += t.bytes;
                self.texture_notes.extend(note);
                self.textures.push(t);
            }
            self.texture_upload_ms += started.elapsed().as_secs_f64() * 1e3;
            let mut table = GpuMaterial::table(&frame.assets);
            self.material_count = table.len() as u32;
            // The deferred passes bind the first MAX_MATERIALS entries as a uniform
            // array of that length: pad to it.
            if table.len() < MAX_MATERIALS {
                table.resize(MAX_MATERIALS, table[0]);
            }
            self.materials
                .write(device, queue, bytemuck::cast_slice(&table));
            bytes += (table.len() * size_of::<GpuMaterial>()) as u64;
            let textures = self.textures.len();
            self.material_kinds = frame
                .assets
                .materials
                .iter()
                .map(MaterialKind::of)
                .collect();
            self.kinds_used = [true, false, false];
            for k in self.material_kinds.iter().filter(|k| !k.blended) {
                self.kinds_used[super::passes::kind_index(*k)] = true;
            }
            self.material_slots = frame
                .assets
                .materials
                .iter()
                .map(|m| {
                    [
                        (&m.base_color_texture, true),
                        (&m.metallic_roughness_texture, false),
                        (&m.normal_texture, false),
                        (&m.occlusion_texture, false),
                        (&m.emissive_texture, true),
                    ]
                    .map(|(t, srgb)| {
                        t.as_ref()
                            .filter(|t| (t.texture.0 as usize) < textures)
                            .map(|t| (t.texture.0 as usize, srgb, t.sampler))
                    })
                })
                .collect();
            for slots in &self.material_slots {
                for (_, _, sampler) in slots.iter().flatten() {
                    self.samplers.get(device, sampler);
                }
            }
            self.material_maps = Some(super::textures::maps_buffer(device, &frame.assets));
            self.assets = Some(frame.assets.clone());
            self.bindings_version += 1;
        }

        let lm_generation = frame.lightmaps.as_ref().map(|l| l.generation);
        self.lightmap_filter = frame
            .lightmaps
            .as_ref()
            .map_or_else(Default::default, |l| l.filter);
        if self.lightmap_generation != lm_generation {
            bytes += self.upload_atlases(device, queue, frame);
            self.lightmap_generation = lm_generation;
        }
        let instance_key = (
            frame.instances_generation,
            Arc::as_ptr(&frame.visible) as usize,
            frame.visible.len(),
            lm_generation,
        );
        if self.instance_key != Some(instance_key) || !same_store {
            // Lightmapped instances: their corners de-indexed with the atlas UVs, rebuilt
            // only when which instances are lightmapped (or with what) changed, not when
            // some other instance moved.
            let mut layout: Vec<(usize, u32, u32)> = Vec::new();
            self.lightmaps_ignored.clear();
            if let Some(lm) = &frame.lightmaps {
                for (i, inst) in frame.instances.iter().enumerate() {
                    let Some(e) = inst.lightmap else { continue };
                    let Some(mesh) = frame.assets.meshes.get(inst.mesh.0 as usize) else {
                        continue;
                    };
                    // An entry that does not fit the mesh: drawn (and lit) as unbaked,
                    // and the stats say why.
                    let reason = match lm.entries.get(e as usize) {
                        None => Some(format!(
                            "no lightmap entry {e}: the lightmaps hold {}",
                            lm.entries.len()
                        )),
                        Some(entry) if entry.corner_uvs.len() != mesh.indices.len() => {
                            Some(format!(
                                "entry {e} has {} corners, the instance's mesh draws {}",
                                entry.corner_uvs.len(),
                                mesh.indices.len()
                            ))
                        }
                        Some(_) if mesh.indices.is_empty() => {
                            Some("the instance's mesh has no triangles".to_string())
                        }
                        Some(entry) if entry.atlas as usize >= self.lightmap_atlases.len() => {
                            Some(format!(
                                "entry {e} names atlas {}, the lightmaps have {}",
                                entry.atlas,
                                self.lightmap_atlases.len()
                            ))
                        }
                        Some(_)
                            if mesh
                                .indices
                                .iter()
                                .any(|&k| (k as usize) >= mesh.positions.len()) =>
                        {
                            Some("the instance's mesh indexes past its vertices".to_string())
                        }
                        Some(_) => None,
                    };
                    match reason {
                        None => layout.push((i, inst.mesh.0, e)),
                        Some(reason) => self.lightmaps_ignored.push(IgnoredLightmap {
                            instance: i as u32,
                            entry: e,
                            reason,
                        }),
                    }
                }
            }
            let layout_key = (lm_generation, Arc::as_ptr(&frame.assets) as usize, layout);
            if self.lightmap_layout.as_ref().map(|l| &l.0) != Some(&layout_key) {
                let mut lv: Vec<f32> = Vec::new();
                let mut ranges = Vec::with_capacity(layout_key.2.len());
                if let Some(lm) = &frame.lightmaps {
                    for &(i, mesh, e) in &layout_key.2 {
                        let mesh = &frame.assets.meshes[mesh as usize];
                        let entry = &lm.entries[e as usize];
                        let first = (lv.len() / 10) as u32;
                        for (k, &v) in mesh.indices.iter().enumerate() {
                            let v = v as usize;
                            lv.extend_from_slice(&mesh.positions[v]);
                            lv.extend_from_slice(&mesh.normals[v]);
                            lv.extend_from_slice(&mesh.uvs[v]);
                            lv.extend_from_slice(&entry.corner_uvs[k]);
                        }
                        ranges.push((i, (first, mesh.indices.len() as u32, entry.atlas)));
                    }
                }
                self.lightmap_vertices = (!lv.is_empty()).then(|| {
                    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                        label: Some("lightmapped vertices"),
                        contents: bytemuck::cast_slice(&lv),
                        usage: wgpu::BufferUsages::VERTEX,
                    })
                });
                bytes += (lv.len() * 4) as u64;
                self.lightmap_layout = Some((layout_key, ranges));
            }
            let mut ranges: Vec<Option<(u32, u32, u32)>> = vec![None; frame.instances.len()];
            for &(i, r) in self.lightmap_layout.as_ref().map_or(&[][..], |l| &l.1[..]) {
                ranges[i] = Some(r);
            }
            let blended = |i: u32| {
                let m = frame.instances[i as usize]
                    .material
                    .0
                    .min(self.material_count.saturating_sub(1));
                self.material_kinds
                    .get(m as usize)
                    .is_some_and(|k| k.blended)
            };
            // Blended instances are the transparency pass's, which keeps its own table.
            let mut order: Vec<u32> = frame
                .visible
                .iter()
                .copied()
                .filter(|&i| (frame.instances[i as usize].mesh.0 as usize) < self.meshes.len())
                .filter(|&i| !blended(i))
                .collect();
            order.sort_by_key(|&i| {
                let inst = &frame.instances[i as usize];
                (
                    ranges[i as usize].is_some(),
                    inst.world.determinant() < 0.0,
                    inst.material,
                    inst.mesh,
                    i,
                )
            });
            self.draws.clear();
            self.lightmap_draws.clear();
            self.slot_instances.clone_from(&order);
            let mut gpu = Vec::with_capacity(order.len().max(1));
            for (slot, &i) in order.iter().enumerate() {
                let inst = &frame.instances[i as usize];
                let material = inst.material.0.min(self.material_count.saturating_sub(1));
                let mirrored = inst.world.determinant() < 0.0;
                gpu.push(GpuInstance::new(&inst.world, material));
                if let Some((first_vertex, vertex_count, atlas)) = ranges[i as usize] {
                    self.lightmap_draws.push(LightmapDraw {
                        mirrored,
                        material,
                        instance: slot as u32,
                        first_vertex,
                        vertex_count,
                        atlas,
                    });
                    continue;
                }
                match self.draws.last_mut() {
                    Some(d)
                        if d.mesh == inst.mesh.0
                            && d.material == material
                            && d.mirrored == mirrored =>
                    {
                        d.instance_count += 1
                    }
                    _ => self.draws.push(Draw {
                        mirrored,
                        mesh: inst.mesh.0,
                        lod: 0,
                        material,
                        first_instance: slot as u32,
                        instance_count: 1,
                    }),
                }
            }
            if gpu.is_empty() {
                gpu.push(bytemuck::Zeroable::zeroed());
            }
            self.gpu_instances.clone_from(&gpu);
            if self
                .instances
                .write(device, queue, bytemuck::cast_slice(&gpu))
            {
                self.bindings_version += 1;
            }
            bytes += (gpu.len() * size_of::<GpuInstance>()) as u64;
            self.instance_key = Some(instance_key);
        }

        let cam = frame.view.position();
        let light_key = (
            frame.lights_generation,
            [cam.x.to_bits(), cam.y.to_bits(), cam.z.to_bits()],
        );
        if self.light_key != Some(light_key) {
            let table = light_table(frame);
            if self
                .lights
                .write(device, queue, bytemuck::cast_slice(&table))
            {
                self.bindings_version += 1;
            }
            bytes += (table.len() * size_of::<super::gpu_types::GpuLight>()) as u64;
            let shading: Vec<[[f32; 4]; 4]> = table
                .iter()
                .take(super::passes::LIGHT_WINDOWS_MAX * super::passes::LIGHT_UBO_CAPACITY)
                .map(|l| {
                    [
                        l.position_range,
                        l.radiance_type,
                        l.direction_cos_outer,
                        l.params,
                    ]
                })
                .collect();
            if !shading.is_empty() {
                queue.write_buffer(&self.light_ubo, 0, bytemuck::cast_slice(&shading));
                bytes += (shading.len() * LIGHT_UBO_STRIDE) as u64;
            }
            self.light_count = frame.lights.len() as u32;
            self.light_key = Some(light_key);
        }
        bytes
    }

    /// Uploads the frame's atlases (or drops them); returns the bytes written.
    fn upload_atlases(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        frame: &FrameData,
    ) -> u64 {
        let mut bytes = 0;
        self.lightmap_atlases.clear();
        for a in frame.lightmaps.iter().flat_map(|l| l.atlases.iter()) {
            let (w, h) = (a.width.max(1), a.height.max(1));
            let mut data: Vec<u16> = Vec::with_capacity((w * h * 4) as usize);
            for k in 0..(w * h) as usize {
                let t = a.texels.get(k).copied().unwrap_or([0.0; 4]);
                data.extend([t[0], t[1], t[2], 1.0].map(f16_bits));
            }
            let t = super::passes::environment::rgba16_texture(
                device,
                queue,
                "lightmap atlas",
                (w, h, 1),
                bytemuck::cast_slice(&data),
            );
            bytes += (data.len() * 2) as u64;
            self.lightmap_atlases
                .push(t.create_view(&Default::default()));
        }
        self.lightmaps_version += 1;
        bytes
    }
}

#[cfg(test)]
mod tests {
    use super::f16_bits;

    #[test]
    fn half_conversion_matches_known_values() {
        assert_eq!(f16_bits(0.0), 0);
        assert_eq!(f16_bits(1.0), 0x3c00);
        assert_eq!(f16_bits(-2.0), 0xc000);
        assert_eq!(f16_bits(65504.0), 0x7bff);
        assert_eq!(f16_bits(1e6), 0x7c00);
        assert_eq!(f16_bits(0.333_333_34), 0x3555);
        assert_eq!(f16_bits(5.960_464_5e-8), 0x0001);
        assert_ne!(f16_bits(1.0), f16_bits(1.001));
    }
}
