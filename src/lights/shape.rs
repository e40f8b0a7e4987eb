//! The volume a light can reach and the exact light-versus-box predicate that decides
//! list membership. The grid only proposes candidates; this predicate decides.

use crate::frame::{LightData, LightType};
use crate::math::{Aabb, spot_cone_bounding_sphere};
use glam::Vec3;

/// The larger of two floats as `maxps` computes it (`a > b ? a : b`). For the finite
/// values the grid sees this equals `f32::max`; using one definition everywhere keeps
/// the grid's vectorised test bit-identical to [`LightShape::touches`].
#[inline(always)]
pub(crate) fn fmax(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

/// Distance along one axis from `p` to the interval `[lo, hi]` (0 inside).
#[inline(always)]
pub(crate) fn axis_gap(lo: f32, hi: f32, p: f32) -> f32 {
    fmax(fmax(lo - p, p - hi), 0.0)
}

/// Squared distance from `p` to the box `[min, max]`, summed x, y, z in that order.
#[inline(always)]
pub(crate) fn box_distance2(min: Vec3, max: Vec3, p: Vec3) -> f32 {
    let gx = axis_gap(min.x, max.x, p.x);
    let gy = axis_gap(min.y, max.y, p.y);
    let gz = axis_gap(min.z, max.z, p.z);
    gx * gx + gy * gy + gz * gz
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    /// Reaches no box (NaN range, non-finite position).
    Nothing,
    /// Reaches every non-empty box (directional lights).
    Everywhere,
    /// The test sphere alone (point lights, and spot lights wider than 90°).
    Sphere,
    /// The cone's bounding sphere, then the range ball and the cone itself.
    Cone,
}

/// A light's volume prepared for box tests.
///
/// * A point light reaches the ball of radius `range` around its position.
/// * A spot light reaches the spherical sector of radius `range` and half-angle
///   `acos(cos_outer)` around `direction`. A box is admitted when it meets the sector's
///   bounding sphere ([`spot_cone_bounding_sphere`]), the range ball, and — tested with
///   the box's bounding sphere, so conservatively — the infinite cone. Cones wider than
///   90° (`cos_outer < 0`), NaN angles and zero directions fall back to the range ball.
/// * A directional light reaches every non-empty box.
/// * A negative range reaches as far as its magnitude (the shaders square it); a light
///   with a NaN range or a non-finite position reaches nothing.
///
/// An empty box ([`Aabb::is_empty`]) is reached by no light at all. The shading code gives
/// exactly zero outside these volumes (the range window is 0 at `range`, the spot factor 0
/// at `cos_outer`), so a list built from this predicate never misses a contributing light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightShape {
    kind: Kind,
    /// Test sphere: the range ball, or the cone's bounding sphere.
    center: Vec3,
    radius: f32,
    radius2: f32,
    /// Cone only.
    apex: Vec3,
    axis: Vec3,
    range2: f32,
    cos: f32,
    sin: f32,
}

impl LightShape {
    const NOTHING: LightShape = LightShape {
        kind: Kind::Nothing,
        center: Vec3::ZERO,
        radius: -1.0,
        radius2: -1.0,
        apex: Vec3::ZERO,
        axis: Vec3::ZERO,
        range2: -1.0,
        cos: 0.0,
        sin: 0.0,
    };

    pub fn new(light: &LightData) -> LightShape {
        if light.ty == LightType::Directional {
            return LightShape {
                kind: Kind::Everywhere,
                ..LightShape::NOTHING
            };
        }
        // The shaders square the range, so a negative one reaches as far as its magnitude.
        let range = light.range.abs();
        if range.is_nan() || !light.position.is_finite() {
            return LightShape::NOTHING;
        }
        let sphere = LightShape {
            kind: Kind::Sphere,
            center: light.position,
            radius: range,
            radius2: range * range,
            ..LightShape::NOTHING
        };
        if light.ty == LightType::Point {
            return sphere;
        }
        let Some(axis) = light.direction.try_normalize() else {
            return sphere;
        };
        // Wider than a hemisphere (the sector is not convex), or NaN.
        if light.cos_outer.is_nan() || light.cos_outer < 0.0 || !range.is_finite() {
            return sphere;
        }
        let cos = light.cos_outer.min(1.0);
        let sin = (1.0 - cos * cos).max(0.0).sqrt();
        let (center, radius) = spot_cone_bounding_sphere(light.position, axis, range, cos.acos());
        // A hair of slack against rounding in the trigonometry: the rim touches the sphere.
        let radius = radius * (1.0 + 1e-6);
        LightShape {
            kind: Kind::Cone,
            center,
            radius,
            radius2: radius * radius,
            apex: light.position,
            axis,
            range2: range * range,
            cos,
            sin,
        }
    }

    /// Equality of every field's bits (NaN equals itself, unlike `==`).
    pub(crate) fn same_as(&self, o: &LightShape) -> bool {
        let bits = |s: &LightShape| {
            let f = [
                s.center.x, s.center.y, s.center.z, s.radius, s.radius2, s.apex.x, s.apex.y,
                s.apex.z, s.axis.x, s.axis.y, s.axis.z, s.range2, s.cos, s.sin,
            ];
            (s.kind, f.map(f32::to_bits))
        };
        bits(self) == bits(o)
    }

    /// The sphere the grid bins the light by: `None` for lights that reach everything or
    /// nothing. Point lights: `(position, range)`; spot lights: the cone's bounding sphere.
    pub fn bounding_sphere(&self) -> Option<(Vec3, f32)> {
        matches!(self.kind, Kind::Sphere | Kind::Cone).then_some((self.center, self.radius))
    }

    /// Whether the light reaches no box at all.
    pub fn is_nothing(&self) -> bool {
        self.kind == Kind::Nothing
    }

    /// Whether the light reaches every non-empty box (a directional light).
    pub fn is_everywhere(&self) -> bool {
        self.kind == Kind::Everywhere
    }

    /// Whether the grid can bin this light: a finite test sphere.
    pub(crate) fn is_local(&self) -> bool {
        matches!(self.kind, Kind::Sphere | Kind::Cone)
            && self.center.is_finite()
            && self.radius.is_finite()
    }

    pub(crate) fn is_cone(&self) -> bool {
        self.kind == Kind::Cone
    }

    pub(crate) fn radius2(&self) -> f32 {
        self.radius2
    }

    /// The exact predicate: whether the light can reach some point of `b`.
    pub fn touches(&self, b: &Aabb) -> bool {
        if b.is_empty() {
            return false;
        }
        match self.kind {
            Kind::Nothing => false,
            Kind::Everywhere => true,
            Kind::Sphere => box_distance2(b.min, b.max, self.center) <= self.radius2,
            Kind::Cone => {
                box_distance2(b.min, b.max, self.center) <= self.radius2 && self.cone_rest(b)
            }
        }
    }

    /// The part of the cone test after the bounding sphere: the range ball, then the box's
    /// bounding sphere against the infinite cone. The grid calls this for boxes that passed
    /// the sphere test, so it must stay the tail of [`touches`](Self::touches).
    #[inline]
    pub(crate) fn cone_rest(&self, b: &Aabb) -> bool {
        if box_distance2(b.min, b.max, self.apex) > self.range2 {
            return false;
        }
        // In the plane through the axis and the box centre, with coordinates `along` the
        // axis and `perp` from it, the cone is the wedge within angle θ of the axis.
        let center = b.center();
        let rb = b.half_extent().length();
        let v = center - self.apex;
        let v2 = v.length_squared();
        let along = v.dot(self.axis);
        let perp = (v2 - along * along).max(0.0).sqrt();
        let len = v2.sqrt();
        let reach = rb + 1e-5 * (len + rb);
        if along * self.cos + perp * self.sin < 0.0 {
            // Behind the apex's normal plane of the rim: the apex is the nearest cone point.
            len <= reach
        } else {
            // Signed distance to the rim line (negative inside the cone).
            perp * self.cos - along * self.sin <= reach
        }
    }
}

/// Whether `light` can reach some point of `b`: the predicate that decides list membership
/// (see [`LightShape`] for the volumes).
pub fn light_touches_aabb(light: &LightData, b: &Aabb) -> bool {
    LightShape::new(light).touches(b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::LightKind;
    use glam::Mat4;

    fn spot(pos: Vec3, dir: Vec3, range: f32, outer_deg: f32) -> LightData {
        let world = Mat4::from_translation(pos)
            * Mat4::from_quat(glam::Quat::from_rotation_arc(Vec3::NEG_Z, dir.normalize()));
        LightData::new(
            &LightKind::Spot {
                color: Vec3::ONE,
                intensity: 1.0,
                range,
                inner_angle: 0.0,
                outer_angle: outer_deg.to_radians(),
                radius: 0.0,
            },
            &world,
        )
    }

    fn cube(c: Vec3, h: f32) -> Aabb {
        Aabb {
            min: c - h,
            max: c + h,
        }
    }

    #[test]
    fn spot_rejects_boxes_beside_and_behind_the_cone() {
        let l = spot(Vec3::ZERO, Vec3::X, 10.0, 20.0);
        assert!(light_touches_aabb(&l, &cube(Vec3::new(5.0, 0.0, 0.0), 0.1)));
        assert!(light_touches_aabb(&l, &cube(Vec3::new(5.0, 1.5, 0.0), 0.1)));
        // 45° off the axis, inside the range ball and the bounding sphere's reach.
        assert!(!light_touches_aabb(
            &l,
            &cube(Vec3::new(4.0, 4.0, 0.0), 0.1)
        ));
        assert!(!light_touches_aabb(
            &l,
            &cube(Vec3::new(-1.0, 0.0, 0.0), 0.1)
        ));
        // Past the range along the axis.
        assert!(!light_touches_aabb(
            &l,
            &cube(Vec3::new(10.5, 0.0, 0.0), 0.1)
        ));
        // A box containing the apex.
        assert!(light_touches_aabb(
            &l,
            &cube(Vec3::new(-0.5, 0.0, 0.0), 1.0)
        ));
    }

    #[test]
    fn sampled_sector_points_are_always_admitted() {
        let l = spot(
            Vec3::new(1.0, 2.0, 3.0),
            Vec3::new(0.3, -1.0, 0.4),
            6.0,
            35.0,
        );
        let shape = LightShape::new(&l);
        let axis = l.direction;
        let (u, v) = axis.any_orthonormal_pair();
        let theta = l.cos_outer.acos();
        for i in 0..=10 {
            let phi = theta * i as f32 / 10.0;
            for j in 0..16 {
                let a = std::f32::consts::TAU * j as f32 / 16.0;
                let dir = axis * phi.cos() + (u * a.cos() + v * a.sin()) * phi.sin();
                for k in 0..=10 {
                    let p = l.position + dir * (l.range * k as f32 / 10.0) * 0.9999;
                    assert!(shape.touches(&Aabb { min: p, max: p }), "{p}");
                }
            }
        }
    }

    #[test]
    fn degenerate_lights_and_boxes() {
        let mut point = LightData::new(
            &LightKind::Point {
                color: Vec3::ONE,
                intensity: 1.0,
                range: 0.0,
                radius: 0.0,
            },
            &Mat4::IDENTITY,
        );
        let unit = cube(Vec3::ZERO, 1.0);
        assert!(light_touches_aabb(&point, &unit), "range 0 inside the box");
        assert!(!light_touches_aabb(&point, &cube(Vec3::splat(3.0), 1.0)));
        point.range = -1.0;
        assert!(light_touches_aabb(
            &point,
            &cube(Vec3::new(1.2, 0.0, 0.0), 0.5)
        ));
        assert!(!light_touches_aabb(&point, &cube(Vec3::splat(3.0), 0.5)));
        point.range = f32::NAN;
        assert!(!light_touches_aabb(&point, &unit));
        point.range = f32::INFINITY;
        assert!(light_touches_aabb(&point, &cube(Vec3::splat(1e30), 1.0)));
        assert!(!light_touches_aabb(&point, &Aabb::EMPTY));
        let sun = LightData::new(
            &LightKind::Directional {
                color: Vec3::ONE,
                illuminance: 1.0,
            },
            &Mat4::IDENTITY,
        );
        assert!(light_touches_aabb(&sun, &cube(Vec3::splat(-1e9), 0.0)));
        assert!(!light_touches_aabb(&sun, &Aabb::EMPTY));
    }
}
