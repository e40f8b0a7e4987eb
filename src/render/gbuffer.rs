//! The material-ID G-buffer layout (after Destiny 2014) and CPU mirrors of its
//! packing, used by tests to bound the encoding error.
//!
//! | target | format | bytes | contents |
//! |---|---|---|---|
//! | `albedo` | `Rgba8Unorm` | 4 | base colour RGB, sRGB-encoded by the shader; A ambient occlusion |
//! | `normal_material` | `R32Uint` | 4 | octahedral (mapped) normal 11+11 bits, material ID 10 bits |
//! | `surface` | `Rg8Unorm` | 2 | perceptual roughness, metallic |
//! | depth | `Depth32Float` | 4 | reverse-Z depth (1 = near, 0 = infinity) |
//!
//! | `baked` (frames with lightmaps only) | `Rgba16Float` | 8 | lightmap irradiance RGB, A = 1 where lightmapped |
//! | `emission` (frames with emissive textures only) | `Rgba16Float` | 8 | emitted radiance of textured emitters |
//!
//! Total 14 bytes per pixel including depth (22 in frames with lightmaps); 1024 material
//! IDs. Emission, specular colour, unlit and the rest live in the material table indexed
//! by the ID. Why 14 and not Destiny's 12: with metallic-roughness maps, roughness and
//! metallic vary per pixel, and a 22-bit normal + 10-bit ID + 8-bit occlusion leave no
//! bits in 12 bytes; 12 would need a 9+9-bit normal, 8-bit IDs and 3-bit metallic.

use glam::{Vec2, Vec3};

/// sRGB-encoded in the shader (`encode_albedo` in `common/gbuffer.wgsl`), not by the
/// format, so that forward shading can round exactly as the G-buffer does.
pub const ALBEDO_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
pub const NORMAL_MATERIAL_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Uint;
/// Perceptual roughness and metallic, 8 bits each.
pub const SURFACE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rg8Unorm;
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

pub const NORMAL_BITS: u32 = 11;
pub const MATERIAL_BITS: u32 = 10;
/// Number of distinct material IDs the G-buffer can store.
pub const MAX_MATERIALS: usize = 1 << MATERIAL_BITS;

/// Bytes per pixel of the whole G-buffer, depth included.
pub const BYTES_PER_PIXEL: u32 = 4 + 4 + 2 + 4;

/// The extra target of frames with lightmaps: rgb lightmap irradiance E, a 1 where the
/// pixel is lightmapped (0 elsewhere).
pub const BAKED_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;
/// The extra target of frames that draw materials with emissive textures: their emitted
/// radiance (emission without a texture comes from the material table).
pub const EMISSION_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;

/// Bytes per pixel of the G-buffer in a frame with lightmaps.
pub const BYTES_PER_PIXEL_LIGHTMAPS: u32 = BYTES_PER_PIXEL + 8;

/// A human-readable description of each target, for stats and docs.
pub const LAYOUT: &[(&str, &str, u32)] = &[
    (
        "albedo",
        "Rgba8Unorm: base colour RGB, sRGB-encoded, A ambient occlusion",
        4,
    ),
    (
        "normal_material",
        "R32Uint: octahedral normal 11+11 bits | material ID 10 bits",
        4,
    ),
    ("surface", "Rg8Unorm: perceptual roughness, metallic", 2),
    ("depth", "Depth32Float: reverse-Z", 4),
];

/// The extra target of frames with lightmaps.
pub const LAYOUT_LIGHTMAPS: &[(&str, &str, u32)] = &[(
    "baked",
    "Rgba16Float: lightmap irradiance RGB, A = 1 where lightmapped",
    8,
)];

fn sign_not_zero(v: Vec2) -> Vec2 {
    Vec2::new(
        if v.x >= 0.0 { 1.0 } else { -1.0 },
        if v.y >= 0.0 { 1.0 } else { -1.0 },
    )
}

/// Unit vector to the octahedral square [-1, 1]².
pub fn oct_encode(n: Vec3) -> Vec2 {
    let n = n / (n.x.abs() + n.y.abs() + n.z.abs());
    let p = Vec2::new(n.x, n.y);
    if n.z >= 0.0 {
        p
    } else {
        (Vec2::ONE - Vec2::new(p.y, p.x).abs()) * sign_not_zero(p)
    }
}

pub fn oct_decode(e: Vec2) -> Vec3 {
    let mut n = Vec3::new(e.x, e.y, 1.0 - e.x.abs() - e.y.abs());
    let t = (-n.z).max(0.0);
    n.x += if n.x >= 0.0 { -t } else { t };
    n.y += if n.y >= 0.0 { -t } else { t };
    n.normalize()
}

/// Packs a unit normal and a material ID exactly as `shaders/common/gbuffer.wgsl` does.
pub fn pack_normal_material(n: Vec3, material: u32) -> u32 {
    let max = ((1u32 << NORMAL_BITS) - 1) as f32;
    let e = (oct_encode(n) * 0.5 + 0.5).clamp(Vec2::ZERO, Vec2::ONE);
    let x = (e.x * max).round() as u32;
    let y = (e.y * max).round() as u32;
    x | (y << NORMAL_BITS) | (material.min(MAX_MATERIALS as u32 - 1) << (2 * NORMAL_BITS))
}

pub fn unpack_normal_material(p: u32) -> (Vec3, u32) {
    let mask = (1u32 << NORMAL_BITS) - 1;
    let max = mask as f32;
    let e = Vec2::new((p & mask) as f32, ((p >> NORMAL_BITS) & mask) as f32) / max * 2.0 - 1.0;
    (oct_decode(e), p >> (2 * NORMAL_BITS))
}

/// A unorm8 channel as the G-buffer's `Rgba8Unorm`/`Rg8Unorm` targets store it (albedo
/// alpha = occlusion, roughness, metallic): round to the nearest of 256 levels.
pub fn unorm8(v: f32) -> f32 {
    (v.clamp(0.0, 1.0) * 255.0).round() / 255.0
}

/// Largest error of a [`unorm8`] round trip: half a level.
pub const UNORM8_MAX_ERROR: f32 = 0.5 / 255.0;

/// Worst-case angle between a normal and its round trip, in degrees. Measured by
/// `tests` below over a dense sphere sampling; the bound is asserted there.
pub const NORMAL_MAX_ERROR_DEGREES: f32 = 0.12;

#[cfg(test)]
mod tests {
    use super::*;

    fn fibonacci_sphere(n: usize) -> impl Iterator<Item = Vec3> {
        let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
        (0..n).map(move |i| {
            let y = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
            let r = (1.0 - y * y).sqrt();
            let phi = golden * i as f32;
            Vec3::new(r * phi.cos(), y, r * phi.sin())
        })
    }

    #[test]
    fn normal_round_trip_within_bound() {
        let mut worst = 0.0f32;
        let axes = [Vec3::X, Vec3::Y, Vec3::Z, -Vec3::X, -Vec3::Y, -Vec3::Z];
        for n in fibonacci_sphere(200_000).chain(axes) {
            let (m, id) = unpack_normal_material(pack_normal_material(n, 517));
            assert_eq!(id, 517);
            worst = worst.max(n.dot(m).clamp(-1.0, 1.0).acos().to_degrees());
        }
        assert!(
            worst <= NORMAL_MAX_ERROR_DEGREES,
            "worst normal error {worst}°"
        );
        assert!(
            worst > 0.0,
            "a lossy encoding that reports zero error is not being measured"
        );
    }

    /// The G-buffer shader packs the interpolated normal without normalising it.
    #[test]
    fn packing_ignores_the_normal_length() {
        let mut worst = 0.0f32;
        for n in fibonacci_sphere(20_000) {
            for scale in [0.05, 0.6, 0.97, 1.4, 30.0] {
                let (m, _) = unpack_normal_material(pack_normal_material(n * scale, 3));
                worst = worst.max(n.dot(m).clamp(-1.0, 1.0).acos().to_degrees());
            }
        }
        assert!(
            worst <= NORMAL_MAX_ERROR_DEGREES,
            "worst error {worst}° for unnormalised normals"
        );
    }

    /// Every stored surface value together: normal × roughness × metallic × occlusion ×
    /// material ID through the G-buffer's encodings, with the stated bounds.
    #[test]
    fn surface_round_trip_within_bounds() {
        let (mut normal, mut scalar) = (0.0f32, 0.0f32);
        let levels: Vec<f32> = (0..=64)
            .map(|i| i as f32 / 64.0)
            .chain([0.004, 0.999])
            .collect();
        for (k, n) in fibonacci_sphere(4_000).enumerate() {
            let id = (k * 7) as u32 % MAX_MATERIALS as u32;
            for &r in &levels {
                for &m in levels.iter().step_by(4) {
                    let (back, got_id) = unpack_normal_material(pack_normal_material(n, id));
                    assert_eq!(got_id, id);
                    normal = normal.max(n.dot(back).clamp(-1.0, 1.0).acos().to_degrees());
                    for v in [r, m, 1.0 - r] {
                        scalar = scalar.max((unorm8(v) - v).abs());
                    }
                }
            }
        }
        assert!(normal <= NORMAL_MAX_ERROR_DEGREES, "normal error {normal}°");
        assert!(
            scalar <= UNORM8_MAX_ERROR + 1e-7,
            "roughness/metallic/occlusion error {scalar}"
        );
        assert!(
            scalar > 0.0 && normal > 0.0,
            "a lossy encoding must show some error"
        );
    }

    #[test]
    fn material_ids_round_trip_for_every_id() {
        for id in 0..MAX_MATERIALS as u32 {
            assert_eq!(
                unpack_normal_material(pack_normal_material(
                    Vec3::new(0.3, -0.8, 0.52).normalize(),
                    id
                ))
                .1,
                id
            );
        }
    }

    #[test]
    fn fourteen_bytes_per_pixel() {
        let sum: u32 = LAYOUT.iter().map(|l| l.2).sum();
        assert_eq!(sum, BYTES_PER_PIXEL);
        assert_eq!(
            BYTES_PER_PIXEL,
            ALBEDO_FORMAT.block_copy_size(None).unwrap()
                + NORMAL_MATERIAL_FORMAT.block_copy_size(None).unwrap()
                + SURFACE_FORMAT.block_copy_size(None).unwrap()
                + 4
        );
        assert!(BYTES_PER_PIXEL <= 16 && MAX_MATERIALS >= 256);
        let baked: u32 = LAYOUT_LIGHTMAPS.iter().map(|l| l.2).sum();
        assert_eq!(BYTES_PER_PIXEL + baked, BYTES_PER_PIXEL_LIGHTMAPS);
        assert_eq!(baked, BAKED_FORMAT.block_copy_size(None).unwrap());
    }
}
