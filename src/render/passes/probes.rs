//! Reflection probes' GPU side. A capture renders the scene six times from the probe's
//! centre (90° views of [`CAPTURE_SIZE`]², through the renderer's own frame graph:
//! G-buffer, lights, shadows, the environment; see `Renderer::render_view`), copies
//! each face's HDR radiance into a capture cube (`environment/probe_capture.wgsl`),
//! builds its mips, and prefilters it with the environment's prefilter
//! (`environment/prefilter.wgsl` under `CUBE_SOURCE`) into the probe's layer of a cube
//! array. The array and the probe table are bound in group 0 (bindings 20 and 21) for the
//! `PROBES` lighting variants; frames without probes bind placeholders their shaders
//! never declare.

use super::environment::{
    CUBE_FORMAT, PREFILTER_PATH, PREFILTER_SAMPLES, PrefilterParams, cube_storage_entry,
    float_texture, layout_entry, prefilter_layout,
};
use super::{ShaderVariant, compute_pipeline};
use crate::probes::{CAPTURE_SIZE, CaptureRecord, MAX_PROBES, ProbeShape, ReflectionProbe};
use serde::Serialize;
use std::collections::HashMap;
use wgpu::util::DeviceExt;

/// The prefilter reading a cube (a capture) instead of an equirect.
pub const PREFILTER_CUBE: ShaderVariant = ShaderVariant::new(PREFILTER_PATH, &["CUBE_SOURCE"]);
/// A face view's HDR radiance into the capture cube.
pub const CAPTURE: ShaderVariant = ShaderVariant::new("environment/probe_capture.wgsl", &[]);
/// Mips of a probe's prefiltered cube: mip m holds perceptual roughness m / (mips - 1).
pub const PROBE_MIPS: u32 = 6;
/// Mips of the capture cube (down to 1×1), which the prefilter's filtered importance
/// sampling reads.
const SOURCE_MIPS: u32 = CAPTURE_SIZE.ilog2() + 1;

/// Mirrors `Probe` in `shaders/common/probes.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuProbe {
    pub center_kind: [f32; 4],
    pub proxy: [f32; 4],
    pub influence: [f32; 4],
}

/// Mirrors `ProbeTable` in `shaders/common/probes.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ProbeTable {
    pub probes: [GpuProbe; MAX_PROBES],
    /// x probe count, y the last mip, z compensation (1 on, 0 off)
    pub params: [f32; 4],
}

impl GpuProbe {
    pub fn new(p: &ReflectionProbe) -> GpuProbe {
        let kind = matches!(p.proxy, ProbeShape::Sphere { .. }) as u32 as f32;
        GpuProbe {
            center_kind: p.position.extend(kind).to_array(),
            proxy: p
                .proxy
                .half_extent()
                .extend(if p.parallax { 1.0 } else { 0.0 })
                .to_array(),
            influence: p
                .influence
                .half_extent()
                .extend(p.blend_distance)
                .to_array(),
        }
    }
}

/// What the frame stats say about one probe.
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct ProbeStats {
    pub name: String,
    pub shape: &'static str,
    pub parallax: bool,
    pub update: String,
    /// Its layer of the cube array.
    pub slot: u32,
    /// Whether this frame captured it, and why (not).
    pub captured: bool,
    /// Its cube comes from the lightmaps' bake (`lamplight bake`) instead of a
    /// capture; `reason` says which file and when it was prefiltered.
    pub baked: bool,
    pub reason: String,
    /// This frame's capture: wall clock from the first face to the prefiltered cube, the
    /// GPU waited for (six face frames, copies, mips, prefilter).
    pub capture_ms: Option<f64>,
    /// The six face frames' passes by GPU timestamps, summed (`None` without
    /// timestamp support), and the copy, mips and prefilter by wall clock, waited for.
    pub faces_gpu_ms: Option<f64>,
    pub prefilter_ms: Option<f64>,
    /// The renderer's frame counter at its last capture.
    pub captured_at_frame: u64,
}

/// What the frame stats say about the reflection probes.
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct ProbeFrameStats {
    /// The frame is shaded with probes (the `PROBES` shader flag).
    pub enabled: bool,
    /// Why not, when not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Side of a capture's faces, and the prefiltered cubes' mips.
    pub capture_size: u32,
    pub mips: u32,
    pub probes: Vec<ProbeStats>,
    /// Probes left out, with why (a [`crate::probes::ProbeError`], or over
    /// [`MAX_PROBES`]).
    pub rejected: Vec<String>,
    /// A probe whose weight is 1 on every visible instance's bounds: no pixel leaves
    /// weight to the environment, whose cube read is then compiled out
    /// (`PROBES_COVER`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub covered_by: Option<String>,
}

#[derive(Debug)]
pub struct ProbesGpu {
    table: wgpu::Buffer,
    /// The prefiltered cubes, six layers per probe slot, once a frame has probes.
    cubes: Option<wgpu::Texture>,
    cubes_view: wgpu::TextureView,
    /// The capture cube (mip 0 from the faces, then its mips).
    source: Option<wgpu::Texture>,
    capture_layout: wgpu::BindGroupLayout,
    prefilter_layout: wgpu::BindGroupLayout,
    capture: Option<wgpu::ComputePipeline>,
    prefilter: Option<wgpu::ComputePipeline>,
    /// Each probe's last capture and slot, by name.
    pub(crate) records: HashMap<String, (CaptureRecord, usize)>,
    /// Each baked probe's lightmaps generation, slot and the frame it was prefiltered.
    pub(crate) baked: HashMap<String, (u64, usize, u64)>,
    /// Counts the frames that had probes (the `Every(n)` policy's clock).
    pub(crate) frame: u64,
    /// Bumped when the bound resources change (the view group is rebuilt).
    pub version: u64,
    /// The probes in the table (`PROBE_LOOP` when more than one).
    table_count: usize,
}

fn cube_array(
    device: &wgpu::Device,
    label: &str,
    size: u32,
    mips: u32,
    layers: u32,
) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width: size,
            height: size,
            depth_or_array_layers: layers,
        },
        mip_level_count: mips,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: CUBE_FORMAT,
        usage: wgpu::TextureUsages::TEXTURE_BINDING
            | wgpu::TextureUsages::STORAGE_BINDING
            | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    })
}

/// A 2D-array view of `layers` layers from `base` at one mip (a storage target).
fn layer_view(t: &wgpu::Texture, mip: u32, base: u32, layers: u32) -> wgpu::TextureView {
    t.create_view(&wgpu::TextureViewDescriptor {
        label: Some("probe cube mip"),
        dimension: Some(wgpu::TextureViewDimension::D2Array),
        base_mip_level: mip,
        mip_level_count: Some(1),
        base_array_layer: base,
        array_layer_count: Some(layers),
        ..Default::default()
    })
}

/// The view group's probe entries (bindings 20 and 21).
pub fn view_layout_entries() -> [wgpu::BindGroupLayoutEntry; 2] {
    [
        super::uniform_entry(20),
        layout_entry(21, float_texture(wgpu::TextureViewDimension::CubeArray)),
    ]
}

impl ProbesGpu {
    pub fn new(device: &wgpu::Device) -> ProbesGpu {
        let placeholder = cube_array(device, "probe cubes (placeholder)", 1, 1, 6);
        let table = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("probe table"),
            contents: bytemuck::bytes_of(&ProbeTable::default()),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        let capture_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("probe capture"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: false },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                super::uniform_entry(1),
                cube_storage_entry(2),
                wgpu::BindGroupLayoutEntry {
                    binding: 3,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Depth,
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
            ],
        });
        let prefilter_layout =
            prefilter_layout(device, "probe prefilter", wgpu::TextureViewDimension::Cube);
        ProbesGpu {
            table,
            cubes_view: placeholder.create_view(&wgpu::TextureViewDescriptor {
                dimension: Some(wgpu::TextureViewDimension::CubeArray),
                ..Default::default()
            }),
            cubes: None,
            source: None,
            capture_layout,
            prefilter_layout,
            capture: None,
            prefilter: None,
            records: HashMap::new(),
            baked: HashMap::new(),
            frame: 0,
            version: 0,
            table_count: 0,
        }
    }

    /// The view group's entries 20 and 21.
    pub fn bindings(&self) -> [wgpu::BindGroupEntry<'_>; 2] {
        [
            wgpu::BindGroupEntry {
                binding: 20,
                resource: self.table.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 21,
                resource: wgpu::BindingResource::TextureView(&self.cubes_view),
            },
        ]
    }

    /// Creates the cube array and the capture cube the first time a frame has probes.
    pub(crate) fn ensure_textures(&mut self, device: &wgpu::Device) {
        if self.cubes.is_some() {
            return;
        }
        let layers = 6 * MAX_PROBES as u32;
        let cubes = cube_array(device, "probe cubes", CAPTURE_SIZE, PROBE_MIPS, layers);
        self.cubes_view = cubes.create_view(&wgpu::TextureViewDescriptor {
            label: Some("probe cubes"),
            dimension: Some(wgpu::TextureViewDimension::CubeArray),
            ..Default::default()
        });
        self.cubes = Some(cubes);
        self.source = Some(cube_array(
            device,
            "probe capture",
            CAPTURE_SIZE,
            SOURCE_MIPS,
            6,
        ));
        self.version += 1;
    }

    /// Writes the probe table: `probes` in slot order, `compensation` on or off.
    pub(crate) fn write_table(
        &mut self,
        queue: &wgpu::Queue,
        probes: &[&ReflectionProbe],
        compensation: bool,
    ) {
        let mut t = ProbeTable::default();
        for (slot, p) in probes.iter().take(MAX_PROBES).enumerate() {
            t.probes[slot] = GpuProbe::new(p);
        }
        t.params = [
            probes.len().min(MAX_PROBES) as f32,
            (PROBE_MIPS - 1) as f32,
            if compensation { 1.0 } else { 0.0 },
            0.0,
        ];
        queue.write_buffer(&self.table, 0, bytemuck::bytes_of(&t));
        self.table_count = probes.len().min(MAX_PROBES);
    }

    /// The probes the table last written holds.
    pub(crate) fn table_count(&self) -> usize {
        self.table_count
    }

    /// Copies `hdr` (a face view's radiance, [`CAPTURE_SIZE`]²) into face `face` of the
    /// capture cube, alpha 1 where `depth` (its G-buffer depth) saw no geometry.
    pub(crate) fn copy_face(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        hdr: &wgpu::TextureView,
        depth: &wgpu::TextureView,
        face: u32,
    ) {
        let source = self.source.as_ref().expect("ensure_textures ran");
        let layout = &self.capture_layout;
        let pipeline = self
            .capture
            .get_or_insert_with(|| compute_pipeline(device, &CAPTURE, &[layout]));
        let params: [u32; 4] = [CAPTURE_SIZE, face, 0, 0];
        let buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("probe capture"),
            contents: bytemuck::bytes_of(&params),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let target = layer_view(source, 0, 0, 6);
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("probe capture"),
            layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(hdr),
                },
                super::buffer_entry(1, &buffer),
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::TextureView(&target),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: wgpu::BindingResource::TextureView(depth),
                },
            ],
        });
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("probe capture"),
        });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("probe capture"),
                timestamp_writes: None,
            });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &group, &[]);
            let g = CAPTURE_SIZE.div_ceil(8);
            pass.dispatch_workgroups(g, g, 1);
        }
        queue.submit([encoder.finish()]);
    }

    /// Writes a baked cube (`texels`: f16 RGBA, six [`CAPTURE_SIZE`]² faces in layer
    /// order) into the capture cube's mip 0, as [`Self::copy_face`] does for a capture.
    pub(crate) fn upload_baked(&mut self, queue: &wgpu::Queue, texels: &[u16]) {
        let source = self.source.as_ref().expect("ensure_textures ran");
        queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: source,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            bytemuck::cast_slice(texels),
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(CAPTURE_SIZE * 8),
                rows_per_image: Some(CAPTURE_SIZE),
            },
            wgpu::Extent3d {
                width: CAPTURE_SIZE,
                height: CAPTURE_SIZE,
                depth_or_array_layers: 6,
            },
        );
    }

    /// Builds the capture cube's mips and prefilters it into `slot`'s six layers of the
    /// cube array (mirror to roughness 1), reading with `sampler` (trilinear, clamped).
    pub(crate) fn prefilter(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        sampler: &wgpu::Sampler,
        slot: usize,
    ) {
        let source = self.source.as_ref().expect("ensure_textures ran");
        let cubes = self.cubes.as_ref().expect("ensure_textures ran");
        let layout = &self.prefilter_layout;
        let pipeline = self
            .prefilter
            .get_or_insert_with(|| compute_pipeline(device, &PREFILTER_CUBE, &[layout]));
        let cube_view = |base: u32, count: Option<u32>| {
            source.create_view(&wgpu::TextureViewDescriptor {
                label: Some("probe capture"),
                dimension: Some(wgpu::TextureViewDimension::Cube),
                base_mip_level: base,
                mip_level_count: count,
                ..Default::default()
            })
        };
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("probe prefilter"),
        });
        let dispatch = |encoder: &mut wgpu::CommandEncoder,
                        read: &wgpu::TextureView,
                        write: &wgpu::TextureView,
                        params: PrefilterParams| {
            let buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("probe prefilter"),
                contents: bytemuck::bytes_of(&params),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("probe prefilter"),
                layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::TextureView(read),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::Sampler(sampler),
                    },
                    super::buffer_entry(2, &buffer),
                    wgpu::BindGroupEntry {
                        binding: 3,
                        resource: wgpu::BindingResource::TextureView(write),
                    },
                ],
            });
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("probe prefilter"),
                timestamp_writes: None,
            });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &group, &[]);
            pass.dispatch_workgroups(params.size.div_ceil(8), params.size.div_ceil(8), 6);
        };
        // The capture's mips: each texel of mip m the mean of its four in mip m - 1.
        for mip in 1..SOURCE_MIPS {
            let read = cube_view(mip - 1, Some(1));
            let write = layer_view(source, mip, 0, 6);
            let params = PrefilterParams {
                size: (CAPTURE_SIZE >> mip).max(1),
                samples: 1,
                roughness: 0.0,
                source_texels: 1.0,
            };
            dispatch(&mut encoder, &read, &write, params);
        }
        let read = cube_view(0, None);
        let texels = 3.0 * std::f32::consts::PI * (CAPTURE_SIZE * CAPTURE_SIZE) as f32;
        for mip in 0..PROBE_MIPS {
            let write = layer_view(cubes, mip, 6 * slot as u32, 6);
            let params = PrefilterParams {
                size: (CAPTURE_SIZE >> mip).max(1),
                samples: PREFILTER_SAMPLES,
                roughness: mip as f32 / (PROBE_MIPS - 1) as f32,
                source_texels: texels,
            };
            dispatch(&mut encoder, &read, &write, params);
        }
        queue.submit([encoder.finish()]);
    }
}
