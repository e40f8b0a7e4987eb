//! Material textures on the GPU: mip chains (sRGB-correct for colour), the samplers of
//! glTF's sampler objects with anisotropic filtering, and each material's `MaterialMaps`.

use crate::scene::{Assets, Filter, Material, Sampler, TextureData, Wrap};
use crate::shading::{linear_to_srgb, srgb_to_linear};
use std::collections::HashMap;
use wgpu::util::DeviceExt;

/// Largest texture side uploaded; larger images are uploaded from the first mip level
/// that fits (and the stats say so). 8192² RGBA8 with mips is 341 MiB.
pub const MAX_TEXTURE_SIZE: u32 = 8192;

/// Anisotropic filtering of trilinear samplers on hardware GPUs.
pub const ANISOTROPY: u16 = 16;

/// On a software (CPU) adapter: every anisotropic tap is a trilinear lookup done in
/// software, and 16 of them made lavapipe's G-buffer pass 7x slower on the textured
/// arena at 720p (BENCHMARKS.md). Trilinear only there.
pub const ANISOTROPY_CPU: u16 = 1;

/// One image on the GPU, viewed as sRGB colour and as linear data.
#[derive(Debug)]
pub struct GpuTexture {
    pub srgb: wgpu::TextureView,
    pub linear: wgpu::TextureView,
    pub bytes: u64,
}

/// What a texture is used as across the materials: colour (sRGB), data (linear), both.
pub fn colour_uses(assets: &Assets) -> Vec<bool> {
    let mut colour = vec![false; assets.textures.len()];
    for m in &assets.materials {
        for (t, srgb) in m.textures() {
            if srgb && let Some(c) = colour.get_mut(t.texture.0 as usize) {
                *c = true;
            }
        }
    }
    colour
}

/// The mip chain of an RGBA8 image, level 0 first, each half the size (rounded down, at
/// least 1) of the one before and a 2×2 box filter of it (the last row or column of an odd
/// level folds into its neighbour). Colour is averaged in linear light, so a checker's
/// far mips keep its brightness; alpha and data channels are averaged as they are.
pub fn mip_chain(width: u32, height: u32, rgba8: &[u8], srgb: bool) -> Vec<(u32, u32, Vec<u8>)> {
    let decode: [f32; 256] = std::array::from_fn(|i| {
        let v = i as f32 / 255.0;
        if srgb { srgb_to_linear(v) } else { v }
    });
    let encode = |v: f32| -> u8 {
        let v = if srgb { linear_to_srgb(v) } else { v };
        (v.clamp(0.0, 1.0) * 255.0).round() as u8
    };
    let mut levels = vec![(width, height, rgba8.to_vec())];
    while let Some((w, h, prev)) = levels.last().filter(|l| l.0 > 1 || l.1 > 1) {
        let (w, h) = (*w as usize, *h as usize);
        let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
        let mut next = vec![0u8; nw * nh * 4];
        for y in 0..nh {
            // Source rows of this texel: 2y, 2y+1, and 2y+2 on the last row of an odd height.
            let ys: &[usize] = &if h == 1 {
                vec![0]
            } else if y == nh - 1 && h % 2 == 1 {
                vec![2 * y, 2 * y + 1, 2 * y + 2]
            } else {
                vec![2 * y, 2 * y + 1]
            };
            for x in 0..nw {
                let xs: Vec<usize> = if w == 1 {
                    vec![0]
                } else if x == nw - 1 && w % 2 == 1 {
                    vec![2 * x, 2 * x + 1, 2 * x + 2]
                } else {
                    vec![2 * x, 2 * x + 1]
                };
                let mut sum = [0.0f32; 4];
                for &sy in ys {
                    for &sx in &xs {
                        let i = (sy * w + sx) * 4;
                        for c in 0..3 {
                            sum[c] += decode[prev[i + c] as usize];
                        }
                        sum[3] += prev[i + 3] as f32 / 255.0;
                    }
                }
                let n = (ys.len() * xs.len()) as f32;
                let o = (y * nw + x) * 4;
                for c in 0..3 {
                    next[o + c] = encode(sum[c] / n);
                }
                next[o + 3] = ((sum[3] / n).clamp(0.0, 1.0) * 255.0).round() as u8;
            }
        }
        levels.push((nw as u32, nh as u32, next));
    }
    levels
}

/// Uploads `tex` with its mip chain, from the first level no larger than `max_size`.
/// Returns the texture and, when it was reduced, a sentence saying so.
pub fn upload(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    tex: &TextureData,
    srgb: bool,
    max_size: u32,
) -> (GpuTexture, Option<String>) {
    let valid = tex.width > 0
        && tex.height > 0
        && tex.rgba8.len() >= tex.width as usize * tex.height as usize * 4;
    let (width, height, pixels): (u32, u32, &[u8]) = if valid {
        (tex.width, tex.height, &tex.rgba8)
    } else {
        (1, 1, &[255, 0, 255, 255])
    };
    let mut levels = mip_chain(width, height, pixels, srgb);
    let skip = levels
        .iter()
        .position(|l| l.0 <= max_size && l.1 <= max_size)
        .unwrap_or(levels.len() - 1);
    let note = (!valid)
        .then(|| format!("texture {:?} has no pixels; magenta stands in", tex.name))
        .or_else(|| {
            (skip > 0).then(|| {
                format!(
                    "texture {:?} is {}x{}; uploaded at {}x{} (the largest side is {max_size})",
                    tex.name, width, height, levels[skip].0, levels[skip].1
                )
            })
        });
    levels.drain(..skip);
    let mut data = Vec::with_capacity(levels.iter().map(|l| l.2.len()).sum());
    for l in &levels {
        data.extend_from_slice(&l.2);
    }
    let texture = device.create_texture_with_data(
        queue,
        &wgpu::TextureDescriptor {
            label: Some(&tex.name),
            size: wgpu::Extent3d {
                width: levels[0].0,
                height: levels[0].1,
                depth_or_array_layers: 1,
            },
            mip_level_count: levels.len() as u32,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba8Unorm,
            usage: wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[wgpu::TextureFormat::Rgba8UnormSrgb],
        },
        wgpu::util::TextureDataOrder::LayerMajor,
        &data,
    );
    let view = |format| {
        texture.create_view(&wgpu::TextureViewDescriptor {
            format: Some(format),
            ..Default::default()
        })
    };
    (
        GpuTexture {
            srgb: view(wgpu::TextureFormat::Rgba8UnormSrgb),
            linear: view(wgpu::TextureFormat::Rgba8Unorm),
            bytes: data.len() as u64,
        },
        note,
    )
}

/// The wgpu sampler of a glTF sampler; trilinear ones filter anisotropically.
pub fn sampler_descriptor(s: &Sampler, anisotropy: u16) -> wgpu::SamplerDescriptor<'static> {
    let address = |w: Wrap| match w {
        Wrap::Repeat => wgpu::AddressMode::Repeat,
        Wrap::MirroredRepeat => wgpu::AddressMode::MirrorRepeat,
        Wrap::ClampToEdge => wgpu::AddressMode::ClampToEdge,
    };
    let filter = |f: Filter| match f {
        Filter::Nearest => wgpu::FilterMode::Nearest,
        Filter::Linear => wgpu::FilterMode::Linear,
    };
    let mip = |f: Filter| match f {
        Filter::Nearest => wgpu::MipmapFilterMode::Nearest,
        Filter::Linear => wgpu::MipmapFilterMode::Linear,
    };
    let trilinear = s.mag_filter == Filter::Linear
        && s.min_filter == Filter::Linear
        && s.mipmaps
        && s.mip_filter == Filter::Linear;
    wgpu::SamplerDescriptor {
        label: Some("material"),
        address_mode_u: address(s.wrap_u),
        address_mode_v: address(s.wrap_v),
        mag_filter: filter(s.mag_filter),
        min_filter: filter(s.min_filter),
        mipmap_filter: mip(s.mip_filter),
        // Without mipmaps only level 0 is read.
        lod_max_clamp: if s.mipmaps { 32.0 } else { 0.0 },
        anisotropy_clamp: if trilinear { anisotropy } else { 1 },
        ..Default::default()
    }
}

/// Samplers by glTF sampler, created on first use.
#[derive(Debug)]
pub struct SamplerCache {
    samplers: HashMap<Sampler, wgpu::Sampler>,
    /// The anisotropy of trilinear samplers ([`ANISOTROPY`], [`ANISOTROPY_CPU`]).
    pub anisotropy: u16,
}

impl Default for SamplerCache {
    fn default() -> Self {
        SamplerCache {
            samplers: HashMap::new(),
            anisotropy: ANISOTROPY,
        }
    }
}

impl SamplerCache {
    pub fn get(&mut self, device: &wgpu::Device, s: &Sampler) -> &wgpu::Sampler {
        let anisotropy = self.anisotropy;
        self.samplers
            .entry(*s)
            .or_insert_with(|| device.create_sampler(&sampler_descriptor(s, anisotropy)))
    }

    /// A sampler [`SamplerCache::get`] created before.
    pub fn cached(&self, s: &Sampler) -> Option<&wgpu::Sampler> {
        self.samplers.get(s)
    }
}

/// `MaterialMaps` in `shaders/common/material.wgsl`, padded to the 256-byte uniform
/// offset alignment so every material's entry can be bound from one buffer.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuMaterialMaps {
    pub slots: [[[f32; 4]; 2]; 5],
    pub base_color: [f32; 4],
    pub factors: [f32; 4],
    pub emissive_cutoff: [f32; 4],
    pub pad: [[f32; 4]; 3],
}

/// Bytes of `MaterialMaps` the shader reads.
pub const MATERIAL_MAPS_SIZE: u64 = 208;

impl GpuMaterialMaps {
    pub fn new(m: &Material, textures: usize) -> GpuMaterialMaps {
        let slot = |t: Option<&crate::scene::TextureRef>| match t {
            Some(t) if (t.texture.0 as usize) < textures => {
                let mat = t.transform.matrix();
                [
                    [
                        mat.x_axis.x,
                        mat.y_axis.x,
                        mat.z_axis.x,
                        t.tex_coord.min(1) as f32,
                    ],
                    [mat.x_axis.y, mat.y_axis.y, mat.z_axis.y, 1.0],
                ]
            }
            _ => [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]],
        };
        GpuMaterialMaps {
            slots: [
                slot(m.base_color_texture.as_ref()),
                slot(m.metallic_roughness_texture.as_ref()),
                slot(m.normal_texture.as_ref()),
                slot(m.occlusion_texture.as_ref()),
                slot(m.emissive_texture.as_ref()),
            ],
            base_color: m.base_color,
            factors: [
                m.metallic.clamp(0.0, 1.0),
                m.roughness.clamp(0.0, 1.0),
                m.normal_scale,
                m.occlusion_strength.clamp(0.0, 1.0),
            ],
            emissive_cutoff: [
                m.emissive[0],
                m.emissive[1],
                m.emissive[2],
                m.alpha_cutoff().unwrap_or(-1.0),
            ],
            pad: [[0.0; 4]; 3],
        }
    }
}

/// Every material's `MaterialMaps`, 256 bytes apart, in one uniform buffer.
pub fn maps_buffer(device: &wgpu::Device, assets: &Assets) -> wgpu::Buffer {
    let mut table: Vec<GpuMaterialMaps> = assets
        .materials
        .iter()
        .map(|m| GpuMaterialMaps::new(m, assets.textures.len()))
        .collect();
    if table.is_empty() {
        table.push(GpuMaterialMaps::new(&Material::default(), 0));
    }
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("material maps"),
        contents: bytemuck::cast_slice(&table),
        usage: wgpu::BufferUsages::UNIFORM,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maps_struct_is_256_bytes() {
        assert_eq!(size_of::<GpuMaterialMaps>(), 256);
    }

    #[test]
    fn srgb_mips_average_in_linear_light() {
        // A black/white checker: its 1×1 mip is half the light, sRGB 188, not 128.
        let px = [
            0u8, 0, 0, 255, 255, 255, 255, 255, 255, 255, 255, 255, 0, 0, 0, 255,
        ];
        let chain = mip_chain(2, 2, &px, true);
        assert_eq!(chain.len(), 2);
        assert_eq!(chain[1].2[0], 188);
        assert_eq!(chain[1].2[3], 255);
        let data = mip_chain(2, 2, &px, false);
        assert_eq!(data[1].2[0], 128);
    }

    #[test]
    fn odd_and_thin_images_reach_one_texel() {
        for (w, h) in [(5, 3), (1, 7), (300, 1), (1, 1)] {
            let px = vec![200u8; (w * h * 4) as usize];
            let chain = mip_chain(w, h, &px, true);
            let last = chain.last().unwrap();
            assert_eq!((last.0, last.1), (1, 1), "{w}x{h}");
            // A flat image stays flat at every level.
            assert!(chain.iter().all(|l| l.2.iter().all(|&v| v == 200)));
        }
    }
}
