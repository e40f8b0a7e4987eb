//! Random numbers and direction sampling for the reference renderer.

use glam::Vec3;
use std::f32::consts::PI;

/// SplitMix64 (Steele, Lea and Flood): a tiny, statistically solid generator whose
/// state can be seeded from any hash, so every (pixel, sample) has its own stream.
#[derive(Clone, Debug)]
pub struct Rng(u64);

fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

const GOLDEN: u64 = 0x9e37_79b9_7f4a_7c15;

impl Rng {
    /// The stream of one sample of one pixel: independent of the order pixels are
    /// rendered in and of the thread that renders them.
    pub fn for_sample(seed: u64, pixel: u64, sample: u64) -> Rng {
        let h = mix(seed.wrapping_add(GOLDEN));
        let h = mix(h ^ pixel.wrapping_mul(GOLDEN));
        Rng(mix(h ^ sample.wrapping_add(0x632b_e59b_d9b4_e019)))
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(GOLDEN);
        mix(self.0)
    }

    /// Uniform in [0, 1).
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
    }
}

/// Two unit vectors completing `n` to a right-handed orthonormal basis (Duff et al.,
/// "Building an Orthonormal Basis, Revisited", JCGT 2017).
pub fn basis(n: Vec3) -> (Vec3, Vec3) {
    let sign = 1.0f32.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (
        Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        Vec3::new(b, sign + n.y * n.y * a, -n.y),
    )
}

fn from_basis(n: Vec3, local: Vec3) -> Vec3 {
    let (t, b) = basis(n);
    t * local.x + b * local.y + n * local.z
}

/// Cosine-weighted direction about `n` (pdf `cos / pi`).
pub fn cosine_hemisphere(n: Vec3, u1: f32, u2: f32) -> Vec3 {
    let r = u1.sqrt();
    let phi = 2.0 * PI * u2;
    let z = (1.0 - u1).max(0.0).sqrt();
    from_basis(n, Vec3::new(r * phi.cos(), r * phi.sin(), z)).normalize()
}

/// Uniform direction within the cone about `axis` with `1 - cos(half angle)` =
/// `one_minus_cos_max` (pdf `1 / (2 pi one_minus_cos_max)`). Taking `1 - cos` keeps
/// precision for tiny cones.
pub fn uniform_cone(axis: Vec3, one_minus_cos_max: f32, u1: f32, u2: f32) -> Vec3 {
    let one_minus_cos = u1 * one_minus_cos_max;
    let cos = 1.0 - one_minus_cos;
    let sin = (one_minus_cos * (2.0 - one_minus_cos)).max(0.0).sqrt();
    let phi = 2.0 * PI * u2;
    from_basis(axis, Vec3::new(sin * phi.cos(), sin * phi.sin(), cos)).normalize()
}

/// A GGX half vector about `n` with density `D(h) (n . h)` (Walter et al. 2007).
pub fn ggx_half_vector(n: Vec3, alpha: f32, u1: f32, u2: f32) -> Vec3 {
    let a2 = alpha * alpha;
    let cos2 = ((1.0 - u1) / (1.0 + (a2 - 1.0) * u1)).clamp(0.0, 1.0);
    let cos = cos2.sqrt();
    let sin = (1.0 - cos2).max(0.0).sqrt();
    let phi = 2.0 * PI * u2;
    from_basis(n, Vec3::new(sin * phi.cos(), sin * phi.sin(), cos)).normalize()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_differ_and_repeat() {
        let a: Vec<u64> = (0..4)
            .map(|_| Rng::for_sample(1, 2, 3).next_u64())
            .collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        let mut seen = std::collections::HashSet::new();
        for s in 0..3 {
            for p in 0..100 {
                for k in 0..4 {
                    assert!(seen.insert(Rng::for_sample(s, p, k).next_u64()));
                }
            }
        }
        let mut r = Rng::for_sample(0, 0, 0);
        let mean = (0..100_000).map(|_| r.next_f32() as f64).sum::<f64>() / 1e5;
        assert!((mean - 0.5).abs() < 0.005, "{mean}");
    }

    #[test]
    fn basis_is_orthonormal() {
        for n in [
            Vec3::Z,
            -Vec3::Z,
            Vec3::X,
            Vec3::new(0.3, -0.4, 0.866).normalize(),
        ] {
            let (t, b) = basis(n);
            assert!(t.dot(n).abs() < 1e-6 && b.dot(n).abs() < 1e-6 && t.dot(b).abs() < 1e-6);
            assert!((t.length() - 1.0).abs() < 1e-6 && (b.length() - 1.0).abs() < 1e-6);
        }
    }

    #[test]
    fn samplers_have_their_densities() {
        // E[cos] under the cosine density is 2/3; the cone stays inside its angle.
        let mut r = Rng::for_sample(7, 0, 0);
        let n = Vec3::new(0.2, 0.9, -0.1).normalize();
        let mut sum = 0.0;
        for _ in 0..100_000 {
            let d = cosine_hemisphere(n, r.next_f32(), r.next_f32());
            assert!(d.dot(n) >= -1e-6);
            sum += d.dot(n) as f64;
            let c = uniform_cone(n, 0.1, r.next_f32(), r.next_f32());
            assert!(c.dot(n) >= 0.9 - 1e-5);
            let h = ggx_half_vector(n, 0.3, r.next_f32(), r.next_f32());
            assert!(h.dot(n) >= -1e-6);
        }
        assert!((sum / 1e5 - 2.0 / 3.0).abs() < 0.005);
    }
}
