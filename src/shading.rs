//! CPU mirror of the shading code in `shaders/common/` (BRDF, lights, tonemapping),
//! so images can be predicted in Rust and compared pixel by pixel.

use crate::frame::{LightData, LightType};
use glam::Vec3;
use std::f32::consts::PI;

pub const MIN_ROUGHNESS: f32 = 0.045;

/// Radiance where no geometry was drawn (also what a ray escaping the scene sees).
pub const BACKGROUND: Vec3 = Vec3::new(0.004, 0.005, 0.008);

/// A shading point: the inputs of `brdf_cos`.
#[derive(Clone, Copy, Debug)]
pub struct Surface {
    pub diffuse_color: Vec3,
    pub f0: Vec3,
    pub alpha: f32,
    pub n: Vec3,
    pub v: Vec3,
}

impl Surface {
    pub fn new(base_color: Vec3, metallic: f32, roughness: f32, n: Vec3, v: Vec3) -> Surface {
        let r = roughness.clamp(MIN_ROUGHNESS, 1.0);
        Surface {
            diffuse_color: base_color * (1.0 - metallic),
            f0: Vec3::splat(0.04).lerp(base_color, metallic),
            alpha: r * r,
            n,
            v,
        }
    }

    /// BRDF times cos(theta_l) for unit irradiance from direction `l`.
    pub fn brdf_cos(&self, l: Vec3) -> Vec3 {
        let n_dot_l = self.n.dot(l);
        if n_dot_l <= 0.0 {
            return Vec3::ZERO;
        }
        let n_dot_v = self.n.dot(self.v).max(1e-4);
        let h = (l + self.v).normalize();
        let n_dot_h = self.n.dot(h).max(0.0);
        let v_dot_h = self.v.dot(h).max(0.0);
        let a2 = self.alpha * self.alpha;
        let dn = n_dot_h * n_dot_h * (a2 - 1.0) + 1.0;
        let d = a2 / (PI * dn * dn);
        let vis = 0.5
            / (n_dot_l * (n_dot_v * n_dot_v * (1.0 - a2) + a2).sqrt()
                + n_dot_v * (n_dot_l * n_dot_l * (1.0 - a2) + a2).sqrt());
        let f = self.f0 + (Vec3::ONE - self.f0) * (1.0 - v_dot_h).powi(5);
        let diffuse = (Vec3::ONE - f) * self.diffuse_color / PI;
        (diffuse + d * vis * f) * n_dot_l
    }
}

/// `(1 - (d/r)^4)^2`, reaching exactly zero at the range.
pub fn range_window(dist2: f32, range: f32) -> f32 {
    let x = dist2 / (range * range);
    let w = (1.0 - x * x).clamp(0.0, 1.0);
    w * w
}

/// A spherical area light (a light with `radius` > 0) as seen from a point: what the
/// reference renderer and the lightmap baker both sample.
#[derive(Clone, Copy, Debug)]
pub struct SphereLightView {
    /// From the point to the centre, its squared length, and the unit axis.
    pub to_center: Vec3,
    pub dist2: f32,
    pub axis: Vec3,
    /// Squared emitter radius.
    pub r2: f32,
    /// Radiance leaving the emitter towards the point (range window and spot cone
    /// applied at the centre), so that its intensity is the point light's: I = L π r².
    pub emitted: Vec3,
}

impl SphereLightView {
    /// `None` when the range window or the spot cone leaves nothing at `p`.
    pub fn new(light: &LightData, p: Vec3) -> Option<SphereLightView> {
        let to_center = light.position - p;
        let dist2 = to_center.length_squared();
        let r2 = light.radius * light.radius;
        let axis = to_center / dist2.sqrt();
        let mut scale = range_window(dist2, light.range);
        if light.ty == LightType::Spot {
            let t = ((-axis).dot(light.direction) - light.cos_outer)
                / (light.cos_inner - light.cos_outer).max(1e-4);
            let t = t.clamp(0.0, 1.0);
            scale *= t * t;
        }
        (scale != 0.0).then(|| SphereLightView {
            to_center,
            dist2,
            axis,
            r2,
            emitted: light.radiance / (PI * r2) * scale,
        })
    }

    /// Whether the point lies inside the emitter (it then fills the hemisphere).
    pub fn inside(&self) -> bool {
        self.dist2 <= self.r2
    }

    /// 1 − cos of the cone the sphere subtends (for `uniform_cone` and its solid angle).
    pub fn one_minus_cos_max(&self) -> f32 {
        let sin2 = self.r2 / self.dist2;
        sin2 / (1.0 + (1.0 - sin2).max(0.0).sqrt())
    }

    /// Distance along unit direction `l` (inside the cone) to the sphere's near surface.
    pub fn hit_distance(&self, l: Vec3) -> f32 {
        let b = l.dot(self.to_center);
        b - (self.r2 - (self.dist2 - b * b)).max(0.0).sqrt()
    }
}

/// Unit vector towards the light and the irradiance on a surface facing it, at world point `p`.
pub fn light_incidence(light: &LightData, p: Vec3) -> (Vec3, Vec3) {
    if light.ty == LightType::Directional {
        return (-light.direction, light.radiance);
    }
    let to_light = light.position - p;
    let dist2 = to_light.length_squared().max(1e-8);
    let l = to_light / dist2.sqrt();
    let mut atten = range_window(dist2, light.range) / dist2.max(1e-4);
    if light.ty == LightType::Spot {
        let t = ((-l).dot(light.direction) - light.cos_outer)
            / (light.cos_inner - light.cos_outer).max(1e-4);
        let t = t.clamp(0.0, 1.0);
        atten *= t * t;
    }
    (l, light.radiance * atten)
}

/// Narkowicz's ACES fit, clamped to [0, 1].
pub fn tonemap_aces(x: Vec3) -> Vec3 {
    ((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14)).clamp(Vec3::ZERO, Vec3::ONE)
}

/// The curve from exposed linear radiance to linear display values in [0, 1], before
/// the sRGB transfer. Each has the same formula here and in `shaders/common/color.wgsl`
/// (`tonemap`, selected by `View::tonemap`, the index in [`Tonemap::ALL`]).
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum Tonemap {
    /// Narkowicz's fit of the ACES filmic curve (lamplight's look so far, kept as the
    /// default so that existing images and baselines do not change).
    #[default]
    Aces,
    /// Troy Sobotka's AgX, the common 6th-order polynomial fit (base look, sRGB
    /// primaries): desaturates bright colours towards white instead of skewing hue.
    Agx,
    /// Khronos PBR Neutral: colours below 0.76 pass unchanged (a base colour of 0.5
    /// shows as 0.5 under a white light of exposed radiance 1), highlights compress.
    PbrNeutral,
    /// No curve: clamped to [0, 1].
    Clamp,
}

impl Tonemap {
    pub const DEFAULT: Tonemap = Tonemap::Aces;
    pub const ALL: [Tonemap; 4] = [
        Tonemap::Aces,
        Tonemap::Agx,
        Tonemap::PbrNeutral,
        Tonemap::Clamp,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Tonemap::Aces => "aces",
            Tonemap::Agx => "agx",
            Tonemap::PbrNeutral => "pbr-neutral",
            Tonemap::Clamp => "clamp",
        }
    }

    /// A name of [`Tonemap::name`]; `none` is `clamp`.
    pub fn parse(s: &str) -> Option<Tonemap> {
        if s == "none" {
            return Some(Tonemap::Clamp);
        }
        Tonemap::ALL.into_iter().find(|t| t.name() == s)
    }

    /// The index the shaders switch on.
    pub fn index(self) -> u32 {
        Tonemap::ALL.iter().position(|t| *t == self).unwrap_or(0) as u32
    }

    pub fn apply(self, x: Vec3) -> Vec3 {
        match self {
            Tonemap::Aces => tonemap_aces(x),
            Tonemap::Agx => tonemap_agx(x),
            Tonemap::PbrNeutral => tonemap_pbr_neutral(x),
            Tonemap::Clamp => x.clamp(Vec3::ZERO, Vec3::ONE),
        }
    }
}

/// AgX: inset to the AgX working space, log2 encoding over [-12.47393, 4.026069] EV
/// around middle grey, the sigmoid's polynomial fit, outset, and the display's 2.2
/// power back to linear. Values below the log range map to 0 (the polynomial's small
/// negative start is clamped), so 0 stays 0.
pub fn tonemap_agx(x: Vec3) -> Vec3 {
    const MIN_EV: f32 = -12.473_931;
    const MAX_EV: f32 = 4.026_069;
    let inset = glam::Mat3::from_cols_array(&[
        0.842_479_06,
        0.042_328_242,
        0.042_375_655,
        0.078_433_6,
        0.878_468_6,
        0.078_433_6,
        0.079_223_745,
        0.079_166_13,
        0.879_142_97,
    ]);
    let outset = glam::Mat3::from_cols_array(&[
        1.196_879,
        -0.052_896_852,
        -0.052_971_635,
        -0.098_020_88,
        1.151_903_1,
        -0.098_043_45,
        -0.099_029_74,
        -0.098_961_18,
        1.151_073_7,
    ]);
    let v = inset * x.max(Vec3::ZERO);
    let v = v.max(Vec3::splat(1e-10)).to_array().map(|c| {
        let t = ((c.log2().clamp(MIN_EV, MAX_EV)) - MIN_EV) / (MAX_EV - MIN_EV);
        let t2 = t * t;
        let t4 = t2 * t2;
        (15.5 * t4 * t2 - 40.14 * t4 * t + 31.96 * t4 - 6.868 * t2 * t + 0.4298 * t2 + 0.1191 * t
            - 0.00232)
            .max(0.0)
    });
    let v = outset * Vec3::from(v);
    v.max(Vec3::ZERO).powf(2.2).min(Vec3::ONE)
}

/// Khronos PBR Neutral (the reference GLSL of KhronosGroup/ToneMapping).
pub fn tonemap_pbr_neutral(c: Vec3) -> Vec3 {
    const START: f32 = 0.8 - 0.04;
    const DESATURATION: f32 = 0.15;
    let c = c.max(Vec3::ZERO);
    let x = c.min_element();
    let offset = if x < 0.08 { x - 6.25 * x * x } else { 0.04 };
    let c = c - offset;
    let peak = c.max_element();
    if peak < START {
        return c.min(Vec3::ONE);
    }
    let d = 1.0 - START;
    let new_peak = 1.0 - d * d / (peak + d - START);
    let c = c * (new_peak / peak);
    let g = 1.0 - 1.0 / (DESATURATION * (peak - new_peak) + 1.0);
    c.lerp(Vec3::splat(new_peak), g).min(Vec3::ONE)
}

pub fn linear_to_srgb(c: f32) -> f32 {
    if c <= 0.003_130_8 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.040_45 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Linear HDR radiance to the 8-bit sRGB value the GPU output holds (ACES).
pub fn display_rgb8(radiance: Vec3, exposure: f32) -> [u8; 3] {
    display_rgb8_with(radiance, exposure, Tonemap::Aces)
}

/// [`display_rgb8`] through `tonemap`.
pub fn display_rgb8_with(radiance: Vec3, exposure: f32, tonemap: Tonemap) -> [u8; 3] {
    let t = tonemap.apply(radiance * exposure);
    [t.x, t.y, t.z].map(|c| (linear_to_srgb(c) * 255.0).round().clamp(0.0, 255.0) as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_is_one_near_and_zero_at_range() {
        assert!((range_window(0.0, 5.0) - 1.0).abs() < 1e-6);
        assert_eq!(range_window(25.0, 5.0), 0.0);
        assert_eq!(range_window(30.0, 5.0), 0.0);
        assert!(range_window(24.0, 5.0) > 0.0);
    }

    #[test]
    fn white_lambert_reflects_irradiance_over_pi() {
        // Rough dielectric seen head-on, lit head-on: diffuse (1-F)/pi plus a small specular lobe.
        let s = Surface::new(Vec3::ONE, 0.0, 1.0, Vec3::Z, Vec3::Z);
        let r = s.brdf_cos(Vec3::Z);
        assert!(r.x > 0.96 / PI && r.x < 1.1 / PI, "{r}");
        assert_eq!(s.brdf_cos(-Vec3::Z), Vec3::ZERO);
    }

    #[test]
    fn tonemaps_map_zero_to_zero_and_are_monotonic() {
        for op in Tonemap::ALL {
            assert_eq!(op.apply(Vec3::ZERO), Vec3::ZERO, "{op:?}");
            // 1e-4 to 1e4 in 1/16 EV steps: a grey ramp rises in every channel; along
            // each primary the displayed luminance rises (AgX lets a saturated
            // primary's own channel dip by < 1e-3 as it desaturates towards white).
            let luma = |c: Vec3| c.dot(Vec3::new(0.2126, 0.7152, 0.0722));
            for dir in [Vec3::ONE, Vec3::X, Vec3::Y, Vec3::Z] {
                let mut last = Vec3::ZERO;
                for i in 0..=16 * 27 {
                    let x = 1e-4 * (i as f32 / 16.0).exp2();
                    let y = op.apply(dir * x);
                    let rises = if dir == Vec3::ONE {
                        y.cmpge(last - 1e-6).all()
                    } else {
                        luma(y) >= luma(last) - 1e-6 && y.cmpge(last - 1e-3).all()
                    };
                    assert!(
                        rises && y.cmple(Vec3::ONE).all() && y.cmpge(Vec3::ZERO).all(),
                        "{op:?} at {x} along {dir}: {y} after {last}"
                    );
                    last = y;
                }
                if dir == Vec3::ONE {
                    assert!(last.min_element() > 0.9, "{op:?} reaches white: {last}");
                }
            }
        }
    }

    #[test]
    fn srgb_round_trip() {
        for i in 0..=255 {
            let c = i as f32 / 255.0;
            assert!((linear_to_srgb(srgb_to_linear(c)) - c).abs() < 1e-5);
        }
    }
}
