//! Watertight ray/triangle intersection (Woop, Benthin and Wald, "Watertight
//! Ray/Triangle Intersection", JCGT 2013): rays through a shared edge or vertex hit at
//! least one of the triangles that share it, so no light leaks through closed meshes.

use glam::{DVec3, Vec3};

/// Per-ray constants of the watertight test: the axis permutation and shear that make
/// the ray direction the +z axis.
#[derive(Clone, Copy, Debug)]
pub struct RayShear {
    origin: Vec3,
    kx: usize,
    ky: usize,
    kz: usize,
    sx: f32,
    sy: f32,
    sz: f32,
}

/// A hit on one triangle: distance and the barycentric weights of `v1` and `v2`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriangleHit {
    pub t: f32,
    pub b1: f32,
    pub b2: f32,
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
        RayShear {
            origin,
            kx,
            ky,
            kz,
            sx: dir[kx] / dir[kz],
            sy: dir[ky] / dir[kz],
            sz: 1.0 / dir[kz],
        }
    }

    /// Two-sided test; hits with `t_min < t <= t_max` count.
    #[inline]
    pub fn intersect(&self, v: &[Vec3; 3], t_min: f32, t_max: f32) -> Option<TriangleHit> {
        let (kx, ky, kz) = (self.kx, self.ky, self.kz);
        let a = v[0] - self.origin;
        let b = v[1] - self.origin;
        let c = v[2] - self.origin;
        let ax = a[kx] - self.sx * a[kz];
        let ay = a[ky] - self.sy * a[kz];
        let bx = b[kx] - self.sx * b[kz];
        let by = b[ky] - self.sy * b[kz];
        let cx = c[kx] - self.sx * c[kz];
        let cy = c[ky] - self.sy * c[kz];
        let mut u = cx * by - cy * bx;
        let mut v_ = ax * cy - ay * cx;
        let mut w = bx * ay - by * ax;
        if u == 0.0 || v_ == 0.0 || w == 0.0 {
            // On an edge in single precision: decide it exactly enough in double.
            let (ax, ay, bx, by, cx, cy) = (
                ax as f64, ay as f64, bx as f64, by as f64, cx as f64, cy as f64,
            );
            u = (cx * by - cy * bx) as f32;
            v_ = (ax * cy - ay * cx) as f32;
            w = (bx * ay - by * ax) as f32;
        }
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
        let t_scaled = u * az + v_ * bz + w * cz;
        let inv = 1.0 / det;
        let t = t_scaled * inv;
        if !(t > t_min && t <= t_max) {
            return None;
        }
        Some(TriangleHit {
            t,
            b1: v_ * inv,
            b2: w * inv,
        })
    }
}

/// Unnormalised geometric normal `(v1 - v0) x (v2 - v0)`, in double precision so thin
/// triangles far from the origin keep a usable direction.
pub fn geometric_normal(v: &[Vec3; 3]) -> Vec3 {
    let (a, b, c) = (v[0].as_dvec3(), v[1].as_dvec3(), v[2].as_dvec3());
    let n: DVec3 = (b - a).cross(c - a);
    n.as_vec3()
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
