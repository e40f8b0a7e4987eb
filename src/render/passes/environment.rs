//! The environment's GPU side: the split-sum BRDF table (computed at start-up), and per
//! environment map, once when it first appears in a frame, the prefilter: the equirect
//! and its mips are uploaded, `shaders/environment/prefilter.wgsl` fills the specular
//! cube's mips (mirror to roughness 1), and the irradiance SH9 goes into a uniform. The
//! results are bound in group 0 (bindings 16–19) for the `ENVIRONMENT` lighting
//! variants; a frame without an environment binds 1×1 placeholders its shaders never
//! declare.

use super::{ShaderVariant, compute_pipeline};
use crate::environment::{BRDF_LUT_SIZE, Environment};
use crate::render::scene_gpu::f16_bits;
use serde::Serialize;
use wgpu::util::DeviceExt;

pub const PREFILTER_PATH: &str = "environment/prefilter.wgsl";
pub const PREFILTER: ShaderVariant = ShaderVariant::new(PREFILTER_PATH, &[]);
/// Side of the specular cube's mip 0 (the mirror, and the sky).
pub const CUBE_SIZE: u32 = 256;
/// Mips of the specular cube: mip m holds perceptual roughness m / (CUBE_MIPS - 1).
pub const CUBE_MIPS: u32 = 6;
/// GGX samples per texel of the rough mips (filtered importance sampling).
pub const PREFILTER_SAMPLES: u32 = 64;
pub(crate) const CUBE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;

/// Mirrors `EnvironmentUniform` in `shaders/common/environment.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct EnvironmentUniform {
    pub sh: [[f32; 4]; 9],
    /// x intensity, y the last mip, z compensation (1 on, 0 off)
    pub params: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct PrefilterParams {
    pub size: u32,
    pub samples: u32,
    pub roughness: f32,
    pub source_texels: f32,
}

/// What the frame stats say about the environment.
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct EnvironmentStats {
    /// The frame lit by an environment map (the `ENVIRONMENT` shader flag).
    pub enabled: bool,
    /// Why not, when not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    pub source: Option<String>,
    pub source_size: Option<[u32; 2]>,
    pub intensity: Option<f32>,
    pub compensation: Option<bool>,
    /// Side of the specular cube's mip 0, and its mip count.
    pub cube_size: Option<u32>,
    pub cube_mips: Option<u32>,
    /// Upload and GPU prefilter time of the environment's first frame (wall clock, the
    /// GPU waited for), and whether this frame did it.
    pub prefilter_ms: Option<f64>,
    pub prefiltered_this_frame: bool,
    pub clamped_texels: u64,
}

#[derive(Debug)]
pub struct EnvironmentGpu {
    uniform: wgpu::Buffer,
    cube_view: wgpu::TextureView,
    lut_view: wgpu::TextureView,
    sampler: wgpu::Sampler,
    prefilter_layout: wgpu::BindGroupLayout,
    prefilter: Option<wgpu::ComputePipeline>,
    /// The [`Environment::id`] the cube holds, and its prefilter time.
    current: Option<(u64, f64)>,
    /// Bumped when the bound resources change (the view group is rebuilt).
    pub version: u64,
}

pub(crate) fn layout_entry(binding: u32, ty: wgpu::BindingType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT | wgpu::ShaderStages::COMPUTE,
        ty,
        count: None,
    }
}

pub(crate) fn float_texture(dim: wgpu::TextureViewDimension) -> wgpu::BindingType {
    wgpu::BindingType::Texture {
        sample_type: wgpu::TextureSampleType::Float { filterable: true },
        view_dimension: dim,
        multisampled: false,
    }
}

/// A compute-written 2D array of cube faces (one mip) in [`CUBE_FORMAT`].
pub(crate) fn cube_storage_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::StorageTexture {
            access: wgpu::StorageTextureAccess::WriteOnly,
            format: CUBE_FORMAT,
            view_dimension: wgpu::TextureViewDimension::D2Array,
        },
        count: None,
    }
}

/// The prefilter's group: the source (`source`: an equirect or a captured cube), its
/// sampler, the parameters and the mip it writes.
pub(crate) fn prefilter_layout(
    device: &wgpu::Device,
    label: &str,
    source: wgpu::TextureViewDimension,
) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(label),
        entries: &[
            layout_entry(0, float_texture(source)),
            layout_entry(
                1,
                wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
            ),
            super::uniform_entry(2),
            cube_storage_entry(3),
        ],
    })
}

/// The view group's environment entries (bindings 16–19).
pub fn view_layout_entries() -> [wgpu::BindGroupLayoutEntry; 4] {
    [
        layout_entry(
            16,
            wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
        ),
        layout_entry(17, float_texture(wgpu::TextureViewDimension::Cube)),
        layout_entry(
            18,
            wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
        ),
        layout_entry(19, float_texture(wgpu::TextureViewDimension::D2)),
    ]
}

fn cube(device: &wgpu::Device, size: u32, mips: u32) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some("environment cube"),
        size: wgpu::Extent3d {
            width: size,
            height: size,
            depth_or_array_layers: 6,
        },
        mip_level_count: mips,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: CUBE_FORMAT,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::STORAGE_BINDING,
        view_formats: &[],
    })
}

fn cube_view(t: &wgpu::Texture) -> wgpu::TextureView {
    t.create_view(&wgpu::TextureViewDescriptor {
        label: Some("environment cube"),
        dimension: Some(wgpu::TextureViewDimension::Cube),
        ..Default::default()
    })
}

fn rgba16(texels: impl Iterator<Item = [f32; 4]>) -> Vec<u8> {
    texels
        .flat_map(|t| t.map(f16_bits))
        .flat_map(u16::to_le_bytes)
        .collect()
}

/// A sampled `Rgba16Float` 2D texture of `(width, height, mips)` from `data` (f16 texels,
/// mip 0 first): the BRDF table, the equirect, the lightmap atlases.
pub(crate) fn rgba16_texture(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    label: &str,
    (width, height, mips): (u32, u32, u32),
    data: &[u8],
) -> wgpu::Texture {
    device.create_texture_with_data(
        queue,
        &wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
            mip_level_count: mips,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba16Float,
            usage: wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        },
        wgpu::util::TextureDataOrder::LayerMajor,
        data,
    )
}

impl EnvironmentGpu {
    /// The placeholders, and the split-sum BRDF table, computed here (start-up).
    pub fn new(device: &wgpu::Device, queue: &wgpu::Queue) -> EnvironmentGpu {
        let lut = crate::environment::brdf_lut();
        let lut_texture = rgba16_texture(
            device,
            queue,
            "environment brdf table",
            (BRDF_LUT_SIZE, BRDF_LUT_SIZE, 1),
            &rgba16(lut.iter().map(|[a, b]| [*a, *b, 0.0, 1.0])),
        );
        let placeholder = cube(device, 1, 1);
        let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("environment"),
            contents: bytemuck::bytes_of(&EnvironmentUniform::default()),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        let clamp = wgpu::AddressMode::ClampToEdge;
        let linear = wgpu::FilterMode::Linear;
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("environment"),
            address_mode_u: clamp,
            address_mode_v: clamp,
            address_mode_w: clamp,
            mag_filter: linear,
            min_filter: linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });
        let prefilter_layout = prefilter_layout(
            device,
            "environment prefilter",
            wgpu::TextureViewDimension::D2,
        );
        EnvironmentGpu {
            uniform,
            cube_view: cube_view(&placeholder),
            lut_view: lut_texture.create_view(&Default::default()),
            sampler,
            prefilter_layout,
            prefilter: None,
            current: None,
            version: 0,
        }
    }

    /// The view group's entries 16–19.
    /// The sampler of binding 18 (the probes' cubes are read with it too).
    pub(crate) fn sampler(&self) -> &wgpu::Sampler {
        &self.sampler
    }

    pub fn bindings(&self) -> [wgpu::BindGroupEntry<'_>; 4] {
        [
            wgpu::BindGroupEntry {
                binding: 16,
                resource: self.uniform.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 17,
                resource: wgpu::BindingResource::TextureView(&self.cube_view),
            },
            wgpu::BindGroupEntry {
                binding: 18,
                resource: wgpu::BindingResource::Sampler(&self.sampler),
            },
            wgpu::BindGroupEntry {
                binding: 19,
                resource: wgpu::BindingResource::TextureView(&self.lut_view),
            },
        ]
    }

    /// Makes `env` the bound environment, prefiltering it if it is new; the stats of it.
    pub fn prepare(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        env: Option<&Environment>,
    ) -> EnvironmentStats {
        let Some(env) = env else {
            return EnvironmentStats {
                reason: Some(
                    "the frame has no environment map: uniform ambient light, and no \
                     image-based-light code is built (no ENVIRONMENT flag)"
                        .into(),
                ),
                ..Default::default()
            };
        };
        let fresh = self.current.is_none_or(|(id, _)| id != env.id);
        if fresh {
            let start = std::time::Instant::now();
            self.prefilter(device, queue, env);
            let _ = device.poll(wgpu::PollType::wait_indefinitely());
            self.current = Some((env.id, start.elapsed().as_secs_f64() * 1e3));
            self.version += 1;
        }
        EnvironmentStats {
            enabled: true,
            reason: None,
            source: Some(env.source.clone()),
            source_size: Some([env.width, env.height]),
            intensity: Some(env.intensity),
            compensation: Some(env.compensation),
            cube_size: Some(CUBE_SIZE),
            cube_mips: Some(CUBE_MIPS),
            prefilter_ms: self.current.map(|(_, ms)| ms),
            prefiltered_this_frame: fresh,
            clamped_texels: env.clamped_texels,
        }
    }

    fn prefilter(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, env: &Environment) {
        let mips = env.mip_chain();
        let data: Vec<u8> = mips
            .iter()
            .flat_map(|(_, _, t)| rgba16(t.iter().map(|c| [c[0], c[1], c[2], 1.0])))
            .collect();
        let source = rgba16_texture(
            device,
            queue,
            "environment equirect",
            (env.width, env.height, mips.len() as u32),
            &data,
        );
        let source_view = source.create_view(&Default::default());
        // Longitude wraps around; latitude clamps at the poles.
        let source_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("environment equirect"),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });
        let target = cube(device, CUBE_SIZE, CUBE_MIPS);
        let layout = &self.prefilter_layout;
        let pipeline = self
            .prefilter
            .get_or_insert_with(|| compute_pipeline(device, &PREFILTER, &[layout]));
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("environment prefilter"),
        });
        let mut keep = Vec::new();
        for mip in 0..CUBE_MIPS {
            let size = (CUBE_SIZE >> mip).max(1);
            let params = PrefilterParams {
                size,
                samples: PREFILTER_SAMPLES,
                roughness: mip as f32 / (CUBE_MIPS - 1) as f32,
                source_texels: (env.width * env.height) as f32,
            };
            let buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("environment prefilter"),
                contents: bytemuck::bytes_of(&params),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let view = target.create_view(&wgpu::TextureViewDescriptor {
                label: Some("environment cube mip"),
                dimension: Some(wgpu::TextureViewDimension::D2Array),
                base_mip_level: mip,
                mip_level_count: Some(1),
                ..Default::default()
            });
            let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("environment prefilter"),
                layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::TextureView(&source_view),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::Sampler(&source_sampler),
                    },
                    super::buffer_entry(2, &buffer),
                    wgpu::BindGroupEntry {
                        binding: 3,
                        resource: wgpu::BindingResource::TextureView(&view),
                    },
                ],
            });
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("environment prefilter"),
                timestamp_writes: None,
            });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &group, &[]);
            pass.dispatch_workgroups(size.div_ceil(8), size.div_ceil(8), 6);
            drop(pass);
            keep.push((buffer, group));
        }
        queue.submit([encoder.finish()]);
        let sh = env.irradiance_sh9();
        let uniform = EnvironmentUniform {
            sh: sh.map(|c| [c.x, c.y, c.z, 0.0]),
            params: [
                env.intensity,
                (CUBE_MIPS - 1) as f32,
                if env.compensation { 1.0 } else { 0.0 },
                0.0,
            ],
        };
        queue.write_buffer(&self.uniform, 0, bytemuck::bytes_of(&uniform));
        self.cube_view = cube_view(&target);
    }
}
