//! Ray origins that cannot re-hit the surface they leave, at any scene scale.
//!
//! Wächter and Binder, "A Fast and Robust Method for Avoiding Self-Intersection"
//! (Ray Tracing Gems, ch. 6): the hit point is moved along the geometric normal by a
//! fixed number of float ULPs, which scales the offset with the magnitude of each
//! coordinate; near the origin, where ULPs become tiny, a small absolute offset is used.

use glam::Vec3;

/// Below this magnitude a coordinate gets the absolute offset instead of the ULP one.
const ORIGIN: f32 = 1.0 / 32.0;
/// Absolute offset (times the normal) near the origin.
const FLOAT_SCALE: f32 = 1.0 / 65536.0;
/// ULPs moved per unit of the normal's component.
const INT_SCALE: f32 = 256.0;

/// Moves `p` off its surface to the side `n` points to.
///
/// `p` should be computed from the barycentric coordinates of the hit (not as
/// `origin + t * dir`, whose error grows with `t`), and `n` must be the geometric
/// normal (unit length) flipped to the side the new ray leaves from.
pub fn offset_ray_origin(p: Vec3, n: Vec3) -> Vec3 {
    let offset = |p: f32, n: f32| -> f32 {
        if p.abs() < ORIGIN {
            return p + FLOAT_SCALE * n;
        }
        let ulps = (INT_SCALE * n) as i32;
        let ulps = if p < 0.0 { -ulps } else { ulps };
        f32::from_bits((p.to_bits() as i32).wrapping_add(ulps) as u32)
    };
    Vec3::new(offset(p.x, n.x), offset(p.y, n.y), offset(p.z, n.z))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offset_moves_to_the_normal_side_at_every_scale() {
        let n = Vec3::new(0.3, -0.5, 0.81).normalize();
        for scale in [0.0, 1e-6, 0.01, 1.0, 100.0, 1e4, 1e6] {
            for sign in [1.0f32, -1.0] {
                let p = Vec3::new(1.0, -2.0, 0.5) * scale * sign;
                let q = offset_ray_origin(p, n);
                assert!((q - p).dot(n) > 0.0, "scale {scale}: {p} -> {q}");
                // Small relative to the coordinates (a few hundred ULPs at most).
                let tol = (p.abs().max_element() * 1e-4).max(1e-4);
                assert!(
                    (q - p).length() < tol,
                    "scale {scale}: moved {}",
                    (q - p).length()
                );
            }
        }
    }
}
