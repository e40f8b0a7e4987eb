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

/// Linear HDR radiance to the 8-bit sRGB value the GPU output holds.
pub fn display_rgb8(radiance: Vec3, exposure: f32) -> [u8; 3] {
    let t = tonemap_aces(radiance * exposure);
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
    fn srgb_round_trip() {
        for i in 0..=255 {
            let c = i as f32 / 255.0;
            assert!((linear_to_srgb(srgb_to_linear(c)) - c).abs() < 1e-5);
        }
    }
}
