//! Small geometric helpers shared by the ECS systems, the renderer and the tests.

use glam::{Mat4, Vec3, Vec4};

/// Axis-aligned bounding box. An empty box has `min > max`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    pub min: Vec3,
    pub max: Vec3,
}

impl Default for Aabb {
    fn default() -> Self {
        Aabb::EMPTY
    }
}

impl Aabb {
    pub const EMPTY: Aabb = Aabb {
        min: Vec3::splat(f32::INFINITY),
        max: Vec3::splat(f32::NEG_INFINITY),
    };

    pub fn from_points(points: impl IntoIterator<Item = Vec3>) -> Aabb {
        points.into_iter().fold(Aabb::EMPTY, |b, p| Aabb {
            min: b.min.min(p),
            max: b.max.max(p),
        })
    }

    pub fn is_empty(&self) -> bool {
        self.min.cmpgt(self.max).any()
    }

    pub fn center(&self) -> Vec3 {
        0.5 * (self.min + self.max)
    }

    pub fn half_extent(&self) -> Vec3 {
        0.5 * (self.max - self.min)
    }

    pub fn union(&self, o: &Aabb) -> Aabb {
        Aabb {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }

    /// The box of this box's eight corners after an affine transform (Arvo's method).
    pub fn transformed(&self, m: &Mat4) -> Aabb {
        if self.is_empty() {
            return *self;
        }
        let c = m.transform_point3(self.center());
        let e = self.half_extent();
        let abs = glam::Mat3::from_cols(
            m.x_axis.truncate().abs(),
            m.y_axis.truncate().abs(),
            m.z_axis.truncate().abs(),
        );
        let r = abs * e;
        Aabb {
            min: c - r,
            max: c + r,
        }
    }
}

/// Six inward-facing planes `n·p + d >= 0` of a view frustum; the far plane may be absent (infinite).
#[derive(Clone, Copy, Debug)]
pub struct Frustum {
    pub planes: [Vec4; 6],
}

impl Frustum {
    /// Planes from a clip-from-world matrix with reverse-Z (near at depth 1, far at depth 0).
    pub fn from_clip_from_world(m: &Mat4) -> Frustum {
        let r = m.transpose();
        let (x, y, z, w) = (r.x_axis, r.y_axis, r.z_axis, r.w_axis);
        let norm = |p: Vec4| {
            let l = p.truncate().length();
            if l > 0.0 { p / l } else { p }
        };
        // Reverse-Z: 0 <= z_clip <= w_clip, z=w is the near plane, z=0 the (possibly infinite) far plane.
        Frustum {
            planes: [
                norm(w + x),
                norm(w - x),
                norm(w + y),
                norm(w - y),
                norm(w - z),
                norm(z),
            ],
        }
    }

    /// Conservative: false only when the box lies wholly outside one plane.
    pub fn intersects_aabb(&self, b: &Aabb) -> bool {
        let c = b.center();
        let e = b.half_extent();
        self.planes.iter().all(|p| {
            let n = p.truncate();
            if n == Vec3::ZERO {
                return true;
            }
            n.dot(c) + p.w + n.abs().dot(e) >= 0.0
        })
    }

    pub fn intersects_sphere(&self, center: Vec3, radius: f32) -> bool {
        self.planes
            .iter()
            .all(|p| p.truncate().dot(center) + p.w >= -radius)
    }
}

/// Reverse-Z, infinite-far, right-handed perspective projection (depth 1 at `near`, 0 at infinity).
pub fn perspective_reverse_z(yfov: f32, aspect: f32, near: f32) -> Mat4 {
    Mat4::perspective_infinite_reverse_rh(yfov, aspect, near)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transformed_box_contains_transformed_corners() {
        let b = Aabb {
            min: Vec3::new(-1.0, -2.0, -0.5),
            max: Vec3::new(1.0, 0.5, 3.0),
        };
        let m = Mat4::from_scale_rotation_translation(
            Vec3::new(2.0, 0.5, 1.0),
            glam::Quat::from_euler(glam::EulerRot::XYZ, 0.3, 1.1, -0.7),
            Vec3::new(5.0, -1.0, 2.0),
        );
        let t = b.transformed(&m);
        for i in 0..8 {
            let p = Vec3::new(
                if i & 1 == 0 { b.min.x } else { b.max.x },
                if i & 2 == 0 { b.min.y } else { b.max.y },
                if i & 4 == 0 { b.min.z } else { b.max.z },
            );
            let q = m.transform_point3(p);
            assert!(
                q.cmpge(t.min - 1e-4).all() && q.cmple(t.max + 1e-4).all(),
                "{q} outside {t:?}"
            );
        }
    }

    #[test]
    fn frustum_culls_behind_and_keeps_in_front() {
        let proj = perspective_reverse_z(1.0, 1.5, 0.1);
        let view = Mat4::look_at_rh(Vec3::ZERO, Vec3::NEG_Z, Vec3::Y);
        let f = Frustum::from_clip_from_world(&(proj * view));
        let in_front = Aabb {
            min: Vec3::new(-1.0, -1.0, -11.0),
            max: Vec3::new(1.0, 1.0, -9.0),
        };
        let behind = Aabb {
            min: Vec3::new(-1.0, -1.0, 9.0),
            max: Vec3::new(1.0, 1.0, 11.0),
        };
        let far_left = Aabb {
            min: Vec3::new(-100.0, -1.0, -2.0),
            max: Vec3::new(-90.0, 1.0, -1.0),
        };
        let very_far = Aabb {
            min: Vec3::new(-1.0, -1.0, -1e6),
            max: Vec3::new(1.0, 1.0, -1e6 + 1.0),
        };
        assert!(f.intersects_aabb(&in_front));
        assert!(!f.intersects_aabb(&behind));
        assert!(!f.intersects_aabb(&far_left));
        assert!(
            f.intersects_aabb(&very_far),
            "infinite far plane must keep distant boxes"
        );
        assert!(
            f.intersects_sphere(Vec3::new(0.0, 0.0, 0.5), 1.0),
            "sphere straddling the near plane"
        );
        assert!(!f.intersects_sphere(Vec3::new(0.0, 0.0, 5.0), 1.0));
    }
}
