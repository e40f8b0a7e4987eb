//! Watertight ray/triangle intersection (Woop, Benthin and Wald, "Watertight
//! Ray/Triangle Intersection", JCGT 2013): rays through a shared edge or vertex hit at
//! least one of the triangles that share it, so no light leaks through closed meshes.
//!
//! The test runs in double precision on the single-precision vertices. Its rounding
//! then stays far below the ray-origin offset even for triangles much larger than
//! their distance from the origin (a 10 km floor under a scene at the origin), whose
//! single-precision error would exceed the offset, and the barycentrics it returns
//! give hit points accurate to the rounding of their own coordinates, which is what
//! [`super::offset_ray_origin`] assumes.

use glam::{DVec3, Vec3};

/// Per-ray constants of the watertight test: the axis permutation and shear that make
/// the ray direction the +z axis.
#[derive(Clone, Copy, Debug)]
pub struct RayShear {
    origin: DVec3,
    kx: usize,
    ky: usize,
    kz: usize,
    sx: f64,
    sy: f64,
    sz: f64,
}

/// A hit on one triangle: distance and the barycentric weights of `v1` and `v2`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriangleHit {
    pub t: f32,
    pub b1: f64,
    pub b2: f64,
}

impl RayShear {
    pub fn new(origin: Vec3, dir: Vec3) -> RayShear {
        let a = dir.abs();
        let kz = if a.x >= a.y && a.x >= a.z {
            0
        } else if a.y >= a.z {
            1
        } else {
            2
        };
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
        if dir[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        let d = dir.as_dvec3();
        RayShear {
            origin: origin.as_dvec3(),
            kx,
            ky,
            kz,
            sx: d[kx] / d[kz],
            sy: d[ky] / d[kz],
            sz: 1.0 / d[kz],
        }
    }

    /// Two-sided test; hits with `t_min < t <= t_max` count.
    #[inline]
    pub fn intersect(&self, v: &[Vec3; 3], t_min: f32, t_max: f32) -> Option<TriangleHit> {
        let (kx, ky, kz) = (self.kx, self.ky, self.kz);
        let a = v[0].as_dvec3() - self.origin;
        let b = v[1].as_dvec3() - self.origin;
        let c = v[2].as_dvec3() - self.origin;
        let ax = a[kx] - self.sx * a[kz];
        let ay = a[ky] - self.sy * a[kz];
        let bx = b[kx] - self.sx * b[kz];
        let by = b[ky] - self.sy * b[kz];
        let cx = c[kx] - self.sx * c[kz];
        let cy = c[ky] - self.sy * c[kz];
        let u = cx * by - cy * bx;
        let v_ = ax * cy - ay * cx;
        let w = bx * ay - by * ax;
        if (u < 0.0 || v_ < 0.0 || w < 0.0) && (u > 0.0 || v_ > 0.0 || w > 0.0) {
            return None;
        }
        let det = u + v_ + w;
        if det == 0.0 {
            return None;
        }
        let az = self.sz * a[kz];
        let bz = self.sz * b[kz];
        let cz = self.sz * c[kz];
        let inv = 1.0 / det;
        let t = (u * az + v_ * bz + w * cz) * inv;
        if !(t > t_min as f64 && t <= t_max as f64) {
            return None;
        }
        // Conservative distance: a t within the rounding error of its own computation
        // may really be <= 0. Bound after Pharr, Jakob and Humphreys, "Physically Based
        // Rendering", 3rd ed., section 3.9.
        let max_x = ax.abs().max(bx.abs()).max(cx.abs());
        let max_y = ay.abs().max(by.abs()).max(cy.abs());
        let max_z = az.abs().max(bz.abs()).max(cz.abs());
        let max_e = u.abs().max(v_.abs()).max(w.abs());
        let delta_z = gamma(3) * max_z;
        let delta_x = gamma(5) * (max_x + max_z);
        let delta_y = gamma(5) * (max_y + max_z);
        let delta_e = 2.0 * (gamma(2) * max_x * max_y + delta_y * max_x + delta_x * max_y);
        let delta_t =
            3.0 * (gamma(3) * max_e * max_z + delta_e * max_z + delta_z * max_e) * inv.abs();
        if t <= delta_t {
            return None;
        }
        let t32 = t as f32;
        if !(t32 > t_min && t32 <= t_max) {
            return None;
        }
        Some(TriangleHit {
            t: t32,
            b1: v_ * inv,
            b2: w * inv,
        })
    }
}

/// Bound on the relative error of `n` chained double-precision operations.
fn gamma(n: u32) -> f64 {
    let e = n as f64 * (f64::EPSILON * 0.5);
    e / (1.0 - e)
}

/// Unnormalised geometric normal `(v1 - v0) x (v2 - v0)`, in double precision so thin
/// triangles far from the origin keep a usable direction.
pub fn geometric_normal(v: &[Vec3; 3]) -> Vec3 {
    let (a, b, c) = (v[0].as_dvec3(), v[1].as_dvec3(), v[2].as_dvec3());
    let n: DVec3 = (b - a).cross(c - a);
    n.as_vec3()
}

/// The point with barycentric weights `(1 - b1 - b2, b1, b2)`, in double precision and
/// rounded once.
pub fn interpolate_position(v: &[Vec3; 3], b1: f64, b2: f64) -> Vec3 {
    let b0 = 1.0 - b1 - b2;
    (v[0].as_dvec3() * b0 + v[1].as_dvec3() * b1 + v[2].as_dvec3() * b2).as_vec3()
}

#[cfg(test)]
mod tests {
    use super::*;

    const TRI: [Vec3; 3] = [
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
    ];

    #[test]
    fn hits_inside_with_barycentrics_and_misses_outside() {
        let s = RayShear::new(Vec3::new(0.25, 0.5, 2.0), Vec3::NEG_Z);
        let h = s.intersect(&TRI, 0.0, f32::INFINITY).unwrap();
        assert!(
            (h.t - 2.0).abs() < 1e-6 && (h.b1 - 0.25).abs() < 1e-6 && (h.b2 - 0.5).abs() < 1e-6
        );
        // From behind too (two-sided), and t_max / t_min bound the hit.
        let s = RayShear::new(Vec3::new(0.25, 0.5, -2.0), Vec3::Z);
        assert!(s.intersect(&TRI, 0.0, f32::INFINITY).is_some());
        assert!(s.intersect(&TRI, 0.0, 1.9).is_none());
        assert!(s.intersect(&TRI, 2.1, 9.0).is_none());
        let s = RayShear::new(Vec3::new(0.8, 0.8, 2.0), Vec3::NEG_Z);
        assert!(s.intersect(&TRI, 0.0, f32::INFINITY).is_none());
    }

    #[test]
    fn shared_edges_leak_no_rays() {
        // A quad of two triangles sharing the diagonal; rays aimed at the diagonal from
        // many origins hit at least one of the two.
        let t0 = [
            Vec3::new(-1.0, -1.0, 0.0),
            Vec3::new(1.0, -1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
        ];
        let t1 = [
            Vec3::new(-1.0, -1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(-1.0, 1.0, 0.0),
        ];
        let mut seed = 1u32;
        let mut rnd = || {
            seed = seed.wrapping_mul(1664525).wrapping_add(1013904223);
            seed as f32 / u32::MAX as f32
        };
        for _ in 0..20000 {
            let s = rnd() * 2.0 - 1.0;
            let target = Vec3::new(s, s, 0.0) * 0.999;
            let origin = Vec3::new(rnd() * 6.0 - 3.0, rnd() * 6.0 - 3.0, 1.0 + rnd() * 5.0) * 7.3;
            let sh = RayShear::new(origin, (target - origin).normalize());
            assert!(
                sh.intersect(&t0, 0.0, f32::INFINITY).is_some()
                    || sh.intersect(&t1, 0.0, f32::INFINITY).is_some(),
                "ray from {origin} to {target} leaked"
            );
        }
    }
}
