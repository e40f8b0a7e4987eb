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

    /// The eight corners, corner `k` taking `max` on axis `a` where bit `a` of `k` is set.
    pub fn corners(&self) -> [Vec3; 8] {
        std::array::from_fn(|k| {
            Vec3::new(
                if k & 1 == 0 { self.min.x } else { self.max.x },
                if k & 2 == 0 { self.min.y } else { self.max.y },
                if k & 4 == 0 { self.min.z } else { self.max.z },
            )
        })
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
/// The largest length an axis of `m` scales to: what a distance in object space may
/// grow to in world space.
pub fn max_axis_scale(m: &Mat4) -> f32 {
    m.x_axis
        .truncate()
        .length()
        .max(m.y_axis.truncate().length())
        .max(m.z_axis.truncate().length())
}

pub fn perspective_reverse_z(yfov: f32, aspect: f32, near: f32) -> Mat4 {
    Mat4::perspective_infinite_reverse_rh(yfov, aspect, near)
}

/// The smallest sphere containing a spot light's volume: every point within `range` of
/// `apex` and within `half_angle` of the unit axis `direction` (a spherical sector: a cone
/// of slant length `range` plus its spherical cap). `half_angle` is clamped to [0, pi/2].
///
/// For `half_angle <= 45°` the sphere passes through the apex and the rim circle: radius
/// `range / (2 cos θ)`, centred that far along the axis. Beyond 45° the apex falls inside
/// the sphere on the rim circle: radius `range sin θ`, centred `range cos θ` along the axis.
/// Either way the cap lies inside (a cap point at angle φ <= θ is within the sphere exactly
/// when cos φ >= cos θ), and since the sector is convex for θ <= 90° so is everything else.
/// (A flat-based cone of *height* `range` would be the wrong volume: its rim lies
/// `range / cos θ` from the apex, beyond the light's reach.)
pub fn spot_cone_bounding_sphere(
    apex: Vec3,
    direction: Vec3,
    range: f32,
    half_angle: f32,
) -> (Vec3, f32) {
    let theta = half_angle.clamp(0.0, std::f32::consts::FRAC_PI_2);
    let (sin, cos) = theta.sin_cos();
    let range = range.max(0.0);
    let (distance, radius) = if theta <= std::f32::consts::FRAC_PI_4 {
        let r = range / (2.0 * cos);
        (r, r)
    } else {
        (range * cos, range * sin)
    };
    (apex + direction * distance, radius)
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

    #[test]
    fn spot_cone_sphere_contains_sampled_sector_and_is_tight() {
        let apex = Vec3::new(1.0, -2.0, 0.5);
        let axis = Vec3::new(0.3, -1.0, 0.2).normalize();
        // Two unit vectors orthogonal to the axis and to each other.
        let u = axis.any_orthonormal_vector();
        let v = axis.cross(u);
        let range = 7.5;
        for deg in [1.0f32, 10.0, 30.0, 44.0, 45.0, 46.0, 60.0, 80.0, 90.0] {
            let theta = deg.to_radians();
            let (center, radius) = spot_cone_bounding_sphere(apex, axis, range, theta);
            assert!(
                radius <= range * 1.0001,
                "{deg}°: never larger than the range sphere"
            );
            let tol = 1e-4 * range;
            let mut farthest = 0.0f32;
            for i in 0..=16 {
                let phi = theta * i as f32 / 16.0; // angle from the axis
                for j in 0..32 {
                    let a = std::f32::consts::TAU * j as f32 / 32.0;
                    let dir = axis * phi.cos() + (u * a.cos() + v * a.sin()) * phi.sin();
                    for k in 0..=8 {
                        let p = apex + dir * (range * k as f32 / 8.0);
                        let d = p.distance(center);
                        assert!(
                            d <= radius + tol,
                            "{deg}°: point at angle {phi}, distance {} outside by {}",
                            range * k as f32 / 8.0,
                            d - radius
                        );
                        farthest = farthest.max(d);
                    }
                }
            }
            // Tight: some point of the sector (the rim, or the apex) touches the sphere.
            assert!(
                farthest >= radius - tol,
                "{deg}°: sphere not tight ({farthest} < {radius})"
            );
        }
    }

    #[test]
    fn spot_cone_sphere_known_values() {
        let (c, r) = spot_cone_bounding_sphere(Vec3::ZERO, Vec3::NEG_Z, 10.0, 30f32.to_radians());
        let expect = 10.0 / (2.0 * 30f32.to_radians().cos());
        assert!((r - expect).abs() < 1e-4 && (c - Vec3::new(0.0, 0.0, -expect)).length() < 1e-4);
        let (c, r) = spot_cone_bounding_sphere(Vec3::ZERO, Vec3::NEG_Z, 10.0, 60f32.to_radians());
        assert!(
            (r - 10.0 * 60f32.to_radians().sin()).abs() < 1e-4
                && (c - Vec3::new(0.0, 0.0, -5.0)).length() < 1e-4
        );
        let (c, r) =
            spot_cone_bounding_sphere(Vec3::ZERO, Vec3::X, 4.0, std::f32::consts::FRAC_PI_2);
        assert!(
            (r - 4.0).abs() < 1e-4 && c.length() < 1e-4,
            "a hemisphere is bounded by the range sphere"
        );
    }
}
