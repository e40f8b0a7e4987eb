//! CPU texture sampling and material evaluation at a surface point: what the reference
//! renderer and the lightmap baker shade with, and what the GPU's material code
//! mirrors. The conventions are [`material`](super::Material)'s; in addition:
//!
//! - **Sampling** reads the base mip only and filters with the sampler's `mag_filter`
//!   (its `min_filter` and mips are ignored: the reference box-filters over the pixel by
//!   supersampling). Linear filtering is bilinear between texel centres, each texel
//!   sRGB-decoded first when the slot is colour (as an `Rgba8UnormSrgb` texture filters).
//!   Wrap modes apply per axis to integer texel coordinates. A non-finite UV reads texel
//!   (0, 0). A missing texture (id out of range, empty image, short pixel buffer)
//!   samples as `(1, 1, 1, 1)`, so the slot is its factor alone.
//! - **UV set**: `tex_coord == 1` reads `uv1`, anything else `uv0`; a mesh without
//!   `TEXCOORD_1` has `uv1 = (0, 0)`. The slot's transform then applies.
//! - **Normal map**: `n` and `tangent` are the interpolated, world-space vertex normal
//!   and tangent as the mesh gives them (not flipped for the back face; the tangent's
//!   `w` already includes the sign of the instance's determinant, so that
//!   `B = cross(N, T) * w` holds in world space). `N = normalize(n)`,
//!   `T = normalize(t - N dot(N, t))` (Gram-Schmidt), `B = cross(N, T) * sign(w)`;
//!   on a back face (`front == false`) N, T and B are all negated. Then
//!   `normalize(T x + B y + N z)` with `(x, y, z) = texel * 2 - 1`, `(x, y) *=
//!   normal_scale`. Without a usable tangent (none, zero, parallel to N) or with a
//!   degenerate result, the normal map is skipped and the (flipped) N is used.
//! - **Emission** is towards the viewer: a back face emits only when the material is
//!   double-sided.
//! - **Alpha** is `base_color.a * texel.a`; a masked material discards the point when
//!   `alpha < cutoff`. A `Blend` material is cut out for every ray that asks
//!   [`is_cut_out`]: it casts no shadow and bounces nothing; the reference composites
//!   it along camera rays instead (`reference::integrator`).

use super::{Filter, Material, Sampler, TextureData, TextureRef, Wrap};
use crate::shading::srgb_to_linear;
use glam::{Vec2, Vec3, Vec4, Vec4Swizzles};
use std::sync::LazyLock;

static SRGB: LazyLock<[f32; 256]> =
    LazyLock::new(|| std::array::from_fn(|i| srgb_to_linear(i as f32 / 255.0)));

/// A material evaluated at one surface point. Colours are linear.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceSample {
    pub base_color: Vec3,
    pub alpha: f32,
    pub metallic: f32,
    /// Perceptual roughness (not clamped).
    pub roughness: f32,
    /// `1 + strength * (texel.r - 1)`: scales ambient and baked (indirect) light only.
    pub occlusion: f32,
    /// Emitted radiance (nits) towards the viewer; zero on a single-sided back face.
    pub emissive: Vec3,
    /// Unit shading normal on the viewer's side, normal map applied.
    pub normal: Vec3,
    /// `KHR_materials_unlit`: the output radiance is `base_color`, nothing else.
    pub unlit: bool,
}

fn is_usable(t: &TextureData) -> bool {
    t.width > 0 && t.height > 0 && t.rgba8.len() >= t.width as usize * t.height as usize * 4
}

/// A texel coordinate wrapped into `[0, size)`.
pub fn wrap_texel(i: i64, size: u32, wrap: Wrap) -> u32 {
    let n = size.max(1) as i64;
    let j = match wrap {
        Wrap::Repeat => i.rem_euclid(n),
        Wrap::MirroredRepeat => {
            let m = i.rem_euclid(2 * n);
            if m >= n { 2 * n - 1 - m } else { m }
        }
        Wrap::ClampToEdge => i.clamp(0, n - 1),
    };
    j as u32
}

fn texel(t: &TextureData, x: u32, y: u32, srgb: bool) -> Vec4 {
    let i = (y as usize * t.width as usize + x as usize) * 4;
    let p = &t.rgba8[i..i + 4];
    let a = p[3] as f32 / 255.0;
    if srgb {
        let lut = &*SRGB;
        Vec4::new(
            lut[p[0] as usize],
            lut[p[1] as usize],
            lut[p[2] as usize],
            a,
        )
    } else {
        Vec4::new(p[0] as f32, p[1] as f32, p[2] as f32, p[3] as f32) / 255.0
    }
}

/// The texture at `uv` (origin at the image's top-left corner) through `sampler`:
/// RGBA, RGB sRGB-decoded when `srgb`, alpha always linear. Base mip, `mag_filter`.
pub fn sample(texture: &TextureData, sampler: &Sampler, uv: Vec2, srgb: bool) -> Vec4 {
    if !is_usable(texture) {
        return Vec4::ONE;
    }
    if !uv.is_finite() {
        return texel(texture, 0, 0, srgb);
    }
    let (w, h) = (texture.width, texture.height);
    let at = |x: i64, y: i64| {
        texel(
            texture,
            wrap_texel(x, w, sampler.wrap_u),
            wrap_texel(y, h, sampler.wrap_v),
            srgb,
        )
    };
    // f64 keeps huge repeat counts exact enough; the casts saturate.
    let x = uv.x as f64 * w as f64;
    let y = uv.y as f64 * h as f64;
    match sampler.mag_filter {
        Filter::Nearest => at(x.floor() as i64, y.floor() as i64),
        Filter::Linear => {
            let (x, y) = (x - 0.5, y - 0.5);
            let (x0, y0) = (x.floor(), y.floor());
            let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
            let (x0, y0) = (x0 as i64, y0 as i64);
            let top = at(x0, y0).lerp(at(x0 + 1, y0), fx);
            let bottom = at(x0, y0 + 1).lerp(at(x0 + 1, y0 + 1), fx);
            top.lerp(bottom, fy)
        }
    }
}

/// The slot's texture coordinate: its UV set, then its transform.
pub fn texture_uv(tex: &TextureRef, uv0: Vec2, uv1: Vec2) -> Vec2 {
    let uv = if tex.tex_coord == 1 { uv1 } else { uv0 };
    if tex.transform.is_identity() {
        uv
    } else {
        tex.transform.apply(uv)
    }
}

/// A material slot sampled at a surface point; `None` when the slot is empty or its
/// texture is missing (the factor alone applies).
pub fn sample_slot(
    tex: Option<&TextureRef>,
    textures: &[TextureData],
    uv0: Vec2,
    uv1: Vec2,
    srgb: bool,
) -> Option<Vec4> {
    let tex = tex?;
    let t = textures
        .get(tex.texture.0 as usize)
        .filter(|t| is_usable(t))?;
    Some(sample(t, &tex.sampler, texture_uv(tex, uv0, uv1), srgb))
}

/// Base colour alpha (factor times texture) at a surface point.
pub fn alpha(material: &Material, textures: &[TextureData], uv0: Vec2, uv1: Vec2) -> f32 {
    let t = sample_slot(
        material.base_color_texture.as_ref(),
        textures,
        uv0,
        uv1,
        true,
    );
    material.base_color[3] * t.map_or(1.0, |t| t.w)
}

/// Whether the alpha test discards this point (`alpha < cutoff`); never for opaque
/// materials, always for blended ones (see the module docs).
pub fn is_cut_out(material: &Material, textures: &[TextureData], uv0: Vec2, uv1: Vec2) -> bool {
    if material.is_blended() {
        return true;
    }
    match material.alpha_cutoff() {
        None => false,
        Some(cutoff) => alpha(material, textures, uv0, uv1) < cutoff,
    }
}

/// The normal-mapped shading normal from a tangent-space texel (`[0, 1]` RGB, linear).
/// See the module docs for the frame; returns the flipped `N` when no frame exists.
pub fn map_normal(n: Vec3, tangent: Option<Vec4>, texel: Vec3, scale: f32, front: bool) -> Vec3 {
    let side = if front { 1.0 } else { -1.0 };
    let n = n.try_normalize().unwrap_or(Vec3::Y);
    let Some(t4) = tangent.filter(|t| t.is_finite()) else {
        return n * side;
    };
    let Some(t) = (t4.xyz() - n * n.dot(t4.xyz())).try_normalize() else {
        return n * side;
    };
    let b = n.cross(t) * if t4.w < 0.0 { -1.0 } else { 1.0 };
    let mut c = texel * 2.0 - Vec3::ONE;
    c.x *= scale;
    c.y *= scale;
    (t * c.x + b * c.y + n * c.z)
        .try_normalize()
        .map_or(n * side, |m| m * side)
}

/// The material at a surface point (see the module docs for every convention).
pub fn evaluate(
    material: &Material,
    textures: &[TextureData],
    uv0: Vec2,
    uv1: Vec2,
    n: Vec3,
    tangent: Option<Vec4>,
    front: bool,
) -> SurfaceSample {
    let m = material;
    let slot = |t: &Option<TextureRef>, srgb| sample_slot(t.as_ref(), textures, uv0, uv1, srgb);
    let base = Vec4::from(m.base_color) * slot(&m.base_color_texture, true).unwrap_or(Vec4::ONE);
    let mr = slot(&m.metallic_roughness_texture, false).unwrap_or(Vec4::ONE);
    let occlusion =
        slot(&m.occlusion_texture, false).map_or(1.0, |t| 1.0 + m.occlusion_strength * (t.x - 1.0));
    let emits = front || m.double_sided;
    let emissive = if emits {
        Vec3::from(m.emissive) * slot(&m.emissive_texture, true).map_or(Vec3::ONE, |t| t.xyz())
    } else {
        Vec3::ZERO
    };
    let normal = match slot(&m.normal_texture, false) {
        Some(t) => map_normal(n, tangent, t.xyz(), m.normal_scale, front),
        None => n.try_normalize().unwrap_or(Vec3::Y) * if front { 1.0 } else { -1.0 },
    };
    SurfaceSample {
        base_color: base.xyz(),
        alpha: base.w,
        metallic: m.metallic * mr.z,
        roughness: m.roughness * mr.y,
        occlusion,
        emissive,
        normal,
        unlit: m.unlit,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{AlphaMode, TextureId, UvTransform};

    /// A `w x h` image from one RGBA value per texel.
    fn image(w: u32, h: u32, px: &[[u8; 4]]) -> TextureData {
        TextureData {
            name: "t".into(),
            width: w,
            height: h,
            rgba8: px.concat(),
        }
    }

    /// 2x1: black | white, linear.
    fn ramp() -> TextureData {
        image(2, 1, &[[0, 0, 0, 0], [255, 255, 255, 255]])
    }

    fn sampler(wrap: Wrap, filter: Filter) -> Sampler {
        Sampler {
            wrap_u: wrap,
            wrap_v: wrap,
            mag_filter: filter,
            ..Default::default()
        }
    }

    fn red(t: &TextureData, s: &Sampler, u: f32) -> f32 {
        sample(t, s, Vec2::new(u, 0.5), false).x
    }

    #[test]
    fn wrap_modes_address_texels() {
        assert_eq!(
            (-3..7)
                .map(|i| wrap_texel(i, 3, Wrap::Repeat))
                .collect::<Vec<_>>(),
            [0, 1, 2, 0, 1, 2, 0, 1, 2, 0]
        );
        assert_eq!(
            (-3..7)
                .map(|i| wrap_texel(i, 3, Wrap::MirroredRepeat))
                .collect::<Vec<_>>(),
            [2, 1, 0, 0, 1, 2, 2, 1, 0, 0]
        );
        assert_eq!(
            (-3..7)
                .map(|i| wrap_texel(i, 3, Wrap::ClampToEdge))
                .collect::<Vec<_>>(),
            [0, 0, 0, 0, 1, 2, 2, 2, 2, 2]
        );
    }

    #[test]
    fn linear_filter_per_wrap_mode_at_the_border() {
        let t = ramp();
        // u = 0 is halfway between texel -1 and texel 0.
        let lin = |w| red(&t, &sampler(w, Filter::Linear), 0.0);
        assert!((lin(Wrap::Repeat) - 0.5).abs() < 1e-6); // texel -1 = white
        assert_eq!(lin(Wrap::ClampToEdge), 0.0); // texel -1 = texel 0
        assert_eq!(lin(Wrap::MirroredRepeat), 0.0); // texel -1 mirrors to 0
        // u = 1.25 (texel 2.5 - 0.5 = 2.0): repeat -> texel 0, mirror -> texel 1, clamp -> 1.
        assert_eq!(red(&t, &sampler(Wrap::Repeat, Filter::Linear), 1.25), 0.0);
        assert_eq!(
            red(&t, &sampler(Wrap::MirroredRepeat, Filter::Linear), 1.25),
            1.0
        );
        assert_eq!(
            red(&t, &sampler(Wrap::ClampToEdge, Filter::Linear), 1.25),
            1.0
        );
        // Mirrored: u in (1, 2) reads the image backwards; u = 1.75 is texel 0.
        assert_eq!(
            red(&t, &sampler(Wrap::MirroredRepeat, Filter::Linear), 1.75),
            0.0
        );
        assert_eq!(
            red(&t, &sampler(Wrap::ClampToEdge, Filter::Linear), -5.0),
            0.0
        );
        assert_eq!(
            red(&t, &sampler(Wrap::ClampToEdge, Filter::Linear), 9.0),
            1.0
        );
        // Per axis: clamp u, repeat v.
        let s = Sampler {
            wrap_u: Wrap::ClampToEdge,
            wrap_v: Wrap::Repeat,
            ..Default::default()
        };
        let t2 = image(1, 2, &[[0; 4], [255; 4]]);
        assert!((sample(&t2, &s, Vec2::new(7.0, 0.0), false).x - 0.5).abs() < 1e-6);
    }

    #[test]
    fn nearest_vs_linear() {
        let t = ramp();
        let near = sampler(Wrap::Repeat, Filter::Nearest);
        let lin = sampler(Wrap::Repeat, Filter::Linear);
        assert_eq!(red(&t, &near, 0.49), 0.0);
        assert_eq!(red(&t, &near, 0.51), 1.0);
        assert_eq!(red(&t, &near, 0.0), 0.0);
        assert_eq!(red(&t, &near, -0.01), 1.0);
        assert!((red(&t, &lin, 0.5) - 0.5).abs() < 1e-6);
        assert!((red(&t, &lin, 0.375) - 0.25).abs() < 1e-6);
        assert_eq!(red(&t, &lin, 0.25), 0.0);
        assert_eq!(red(&t, &lin, 0.75), 1.0);
        // Non-finite UV: texel (0, 0).
        assert_eq!(red(&t, &lin, f32::NAN), 0.0);
        assert_eq!(sample(&t, &lin, Vec2::INFINITY, false), Vec4::ZERO);
    }

    #[test]
    fn colour_slots_decode_srgb_and_alpha_stays_linear() {
        let t = image(1, 1, &[[128, 128, 128, 128]]);
        let s = Sampler::default();
        let c = sample(&t, &s, Vec2::splat(0.5), true);
        assert!((c.x - srgb_to_linear(128.0 / 255.0)).abs() < 1e-6);
        assert!((c.w - 128.0 / 255.0).abs() < 1e-6);
        let d = sample(&t, &s, Vec2::splat(0.5), false);
        assert!((d.x - 128.0 / 255.0).abs() < 1e-6);
        // Filtering happens after decoding: the mean of 0 and 1 decoded, not decode(0.5).
        let t = image(2, 1, &[[0, 0, 0, 255], [255, 255, 255, 255]]);
        assert!((sample(&t, &s, Vec2::new(0.5, 0.5), true).x - 0.5).abs() < 1e-6);
    }

    fn tex_ref(id: u32) -> TextureRef {
        TextureRef::new(TextureId(id))
    }

    #[test]
    fn transform_and_uv_set_select_the_texel() {
        // 4x1 of reds 0, 85, 170, 255 (linear slot, nearest).
        let t = image(4, 1, &[[0; 4], [85; 4], [170; 4], [255; 4]]);
        let mut r = tex_ref(0);
        r.sampler = sampler(Wrap::Repeat, Filter::Nearest);
        let at = |r: &TextureRef, uv0: Vec2, uv1: Vec2| {
            (sample_slot(Some(r), std::slice::from_ref(&t), uv0, uv1, false)
                .unwrap()
                .x
                * 255.0)
                .round()
        };
        let (a, b) = (Vec2::new(0.1, 0.5), Vec2::new(0.9, 0.5));
        assert_eq!(at(&r, a, b), 0.0);
        r.tex_coord = 1;
        assert_eq!(at(&r, a, b), 255.0);
        r.tex_coord = 0;
        // offset 0.25: u 0.1 -> 0.35, texel 1.
        r.transform = UvTransform {
            offset: [0.25, 0.0],
            ..Default::default()
        };
        assert_eq!(at(&r, a, b), 85.0);
        // scale 2 then offset: 0.1 -> 0.2 + 0.25 = 0.45, texel 1; 0.3 -> 0.85, texel 3.
        r.transform.scale = [2.0, 1.0];
        assert_eq!(at(&r, Vec2::new(0.3, 0.5), b), 255.0);
        // Rotation by pi/2 (the extension's): (u, v) -> (v, -u); (0.2, 0.6) -> (0.6, -0.2).
        r.transform = UvTransform {
            rotation: std::f32::consts::FRAC_PI_2,
            ..Default::default()
        };
        assert_eq!(at(&r, Vec2::new(0.2, 0.6), b), 170.0);
    }

    #[test]
    fn missing_textures_leave_the_factor() {
        let m = Material {
            base_color: [0.5, 0.25, 1.0, 0.75],
            base_color_texture: Some(tex_ref(9)),
            normal_texture: Some(tex_ref(3)),
            occlusion_texture: Some(tex_ref(0)),
            emissive: [2.0, 0.0, 0.0],
            emissive_texture: Some(tex_ref(1)),
            ..Default::default()
        };
        let broken = TextureData {
            name: "short".into(),
            width: 4,
            height: 4,
            rgba8: vec![0; 12],
        };
        let s = evaluate(&m, &[broken], Vec2::ZERO, Vec2::ZERO, Vec3::Z, None, true);
        assert_eq!(s.base_color, Vec3::new(0.5, 0.25, 1.0));
        assert_eq!(s.alpha, 0.75);
        assert_eq!(s.occlusion, 1.0);
        assert_eq!(s.emissive, Vec3::new(2.0, 0.0, 0.0));
        assert_eq!(s.normal, Vec3::Z);
    }

    #[test]
    fn factors_multiply_texels() {
        // Texture 0: colour (sRGB 255, 0, 255, alpha 51). Texture 1: MR/occlusion data.
        let textures = [
            image(1, 1, &[[255, 0, 255, 51]]),
            image(1, 1, &[[51, 102, 204, 255]]),
        ];
        let m = Material {
            base_color: [0.5, 1.0, 1.0, 1.0],
            base_color_texture: Some(tex_ref(0)),
            metallic: 0.5,
            roughness: 1.0,
            metallic_roughness_texture: Some(tex_ref(1)),
            occlusion_texture: Some(tex_ref(1)),
            occlusion_strength: 0.5,
            emissive: [4.0, 4.0, 4.0],
            emissive_texture: Some(tex_ref(0)),
            unlit: true,
            ..Default::default()
        };
        let s = evaluate(&m, &textures, Vec2::ZERO, Vec2::ZERO, Vec3::Y, None, true);
        assert!((s.base_color - Vec3::new(0.5, 0.0, 1.0)).length() < 1e-6);
        assert!((s.alpha - 0.2).abs() < 1e-6);
        assert!((s.metallic - 0.5 * 0.8).abs() < 1e-6);
        assert!((s.roughness - 0.4).abs() < 1e-6);
        // Occlusion: 1 + 0.5 * (0.2 - 1) = 0.6.
        assert!((s.occlusion - 0.6).abs() < 1e-6);
        assert!((s.emissive - Vec3::new(4.0, 0.0, 4.0)).length() < 1e-5);
        assert!(s.unlit);
        // Strength 1: the texel itself; strength 0: no occlusion.
        for (strength, want) in [(1.0, 0.2), (0.0, 1.0)] {
            let m = Material {
                occlusion_strength: strength,
                ..m.clone()
            };
            let s = evaluate(&m, &textures, Vec2::ZERO, Vec2::ZERO, Vec3::Y, None, true);
            assert!((s.occlusion - want).abs() < 1e-6, "strength {strength}");
        }
    }

    #[test]
    fn emission_of_back_faces_needs_double_sided() {
        let m = Material {
            emissive: [1.0, 2.0, 3.0],
            ..Default::default()
        };
        let eval = |m: &Material, front| {
            evaluate(m, &[], Vec2::ZERO, Vec2::ZERO, Vec3::Y, None, front).emissive
        };
        assert_eq!(eval(&m, true), Vec3::new(1.0, 2.0, 3.0));
        assert_eq!(eval(&m, false), Vec3::ZERO);
        let two = Material {
            double_sided: true,
            ..m
        };
        assert_eq!(eval(&two, false), Vec3::new(1.0, 2.0, 3.0));
    }

    fn normal_material(texel: [u8; 4], scale: f32) -> (Material, [TextureData; 1]) {
        (
            Material {
                normal_texture: Some(tex_ref(0)),
                normal_scale: scale,
                double_sided: true,
                ..Default::default()
            },
            [image(1, 1, &[texel])],
        )
    }

    #[test]
    fn flat_normal_texel_is_the_geometric_normal() {
        // (128, 128, 255) is (0.5, 0.5, 1) up to 8-bit rounding: x = y = 1/255.
        let (m, t) = normal_material([128, 128, 255, 255], 1.0);
        let tangent = Some(Vec4::new(1.0, 0.0, 0.0, 1.0));
        let s = evaluate(&m, &t, Vec2::ZERO, Vec2::ZERO, Vec3::Z, tangent, true);
        assert!((s.normal - Vec3::Z).length() < 0.01, "{}", s.normal);
        // Without a tangent the map is skipped.
        let (m, t) = normal_material([255, 128, 128, 255], 1.0);
        let s = evaluate(&m, &t, Vec2::ZERO, Vec2::ZERO, Vec3::Z, None, true);
        assert_eq!(s.normal, Vec3::Z);
    }

    #[test]
    fn tilted_texel_tilts_towards_the_tangent_and_bitangent() {
        // Texel x = +1, y = 0, z = 0 -> 45 degrees with z = 1: (255, 128, 255) ~ (1, 0, 1).
        let (m, t) = normal_material([255, 128, 255, 255], 1.0);
        // N = +Z, T = +X, w = 1: B = Z x X = +Y.
        let tangent = Some(Vec4::new(1.0, 0.0, 0.0, 1.0));
        let s = evaluate(&m, &t, Vec2::ZERO, Vec2::ZERO, Vec3::Z, tangent, true);
        let want = Vec3::new(1.0, 0.0, 1.0).normalize();
        assert!((s.normal - want).length() < 0.01, "{}", s.normal);
        // Texel y = +1 tilts towards B; w = -1 flips B.
        let (m, t) = normal_material([128, 255, 255, 255], 1.0);
        let s = evaluate(&m, &t, Vec2::ZERO, Vec2::ZERO, Vec3::Z, tangent, true);
        assert!((s.normal - Vec3::new(0.0, 1.0, 1.0).normalize()).length() < 0.01);
        let flipped = Some(Vec4::new(1.0, 0.0, 0.0, -1.0));
        let s = evaluate(&m, &t, Vec2::ZERO, Vec2::ZERO, Vec3::Z, flipped, true);
        assert!((s.normal - Vec3::new(0.0, -1.0, 1.0).normalize()).length() < 0.01);
        // normal_scale scales x and y: 0.5 -> (0.5, 0, 1).
        let (m, t) = normal_material([255, 128, 255, 255], 0.5);
        let s = evaluate(&m, &t, Vec2::ZERO, Vec2::ZERO, Vec3::Z, tangent, true);
        assert!((s.normal - Vec3::new(0.5, 0.0, 1.0).normalize()).length() < 0.01);
        // A tangent not orthogonal to N is orthogonalised first.
        let (m, t) = normal_material([255, 128, 255, 255], 1.0);
        let skew = Some(Vec4::new(2.0, 0.0, 5.0, 1.0));
        let s = evaluate(&m, &t, Vec2::ZERO, Vec2::ZERO, Vec3::Z, skew, true);
        assert!((s.normal - want).length() < 0.01, "{}", s.normal);
    }

    #[test]
    fn back_faces_flip_normal_tangent_and_bitangent() {
        let tangent = Some(Vec4::new(1.0, 0.0, 0.0, 1.0));
        // Flat: the normal faces the back-side viewer.
        let (m, t) = normal_material([128, 128, 255, 255], 1.0);
        let s = evaluate(&m, &t, Vec2::ZERO, Vec2::ZERO, Vec3::Z, tangent, false);
        assert!((s.normal + Vec3::Z).length() < 0.01);
        // Tilted towards +T on the front becomes towards -T on the back, all of it negated.
        for texel in [
            [255, 128, 255, 255],
            [128, 255, 255, 255],
            [40, 200, 180, 255],
        ] {
            let (m, t) = normal_material(texel, 1.0);
            let f = evaluate(&m, &t, Vec2::ZERO, Vec2::ZERO, Vec3::Z, tangent, true);
            let b = evaluate(&m, &t, Vec2::ZERO, Vec2::ZERO, Vec3::Z, tangent, false);
            assert!(
                (f.normal + b.normal).length() < 1e-6,
                "{} {}",
                f.normal,
                b.normal
            );
        }
        // No normal map: the back face's normal is -n.
        let s = evaluate(
            &Material::default(),
            &[],
            Vec2::ZERO,
            Vec2::ZERO,
            Vec3::Y * 3.0,
            None,
            false,
        );
        assert_eq!(s.normal, -Vec3::Y);
    }

    #[test]
    fn alpha_mask_tests_factor_times_texel() {
        let t = [image(2, 1, &[[255, 255, 255, 0], [255, 255, 255, 255]])];
        let mut m = Material {
            base_color_texture: Some(TextureRef {
                sampler: sampler(Wrap::Repeat, Filter::Nearest),
                ..tex_ref(0)
            }),
            ..Default::default()
        };
        let (hole, solid) = (Vec2::new(0.25, 0.5), Vec2::new(0.75, 0.5));
        assert!(!is_cut_out(&m, &t, hole, hole)); // opaque ignores alpha
        m.alpha_mode = AlphaMode::Mask { cutoff: 0.3 };
        assert!(is_cut_out(&m, &t, hole, hole));
        assert!(!is_cut_out(&m, &t, solid, solid));
        m.base_color[3] = 0.25;
        assert!(is_cut_out(&m, &t, solid, solid));
        m.alpha_mode = AlphaMode::Blend; // transparent to rays that do not composite
        m.base_color[3] = 0.6;
        assert!(is_cut_out(&m, &t, solid, solid));
        assert!(is_cut_out(&m, &t, hole, hole));
        m.alpha_mode = AlphaMode::Mask { cutoff: 0.5 };
        // Missing texture: the factor alone.
        m.base_color_texture = Some(tex_ref(5));
        assert!(!is_cut_out(&m, &t, hole, hole));
    }
}
