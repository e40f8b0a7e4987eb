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

/// Importance sampling of an equirectangular environment map (Pharr, Jakob and
/// Humphreys, PBRT 3 §14.2.4): a piecewise-constant 2D distribution over the texels,
/// each weighted by the largest luminance within its bilinear footprint (itself and
/// its eight neighbours, so the density is positive wherever the filtered radiance
/// is) times sin θ of its row (the texel's solid angle); rows by a marginal CDF, then
/// the texel within its row by that row's conditional CDF.
#[derive(Clone, Debug)]
pub struct EnvironmentSampler {
    width: u32,
    height: u32,
    /// `height + 1` entries, 0 to 1.
    marginal: Vec<f32>,
    /// Per row, `width + 1` entries, 0 to 1.
    conditional: Vec<f32>,
    /// Density over the unit square [0, 1]² of each texel.
    texel_pdf: Vec<f32>,
}

fn cdf_index(cdf: &[f32], u: f32) -> usize {
    cdf.partition_point(|&c| c <= u)
        .saturating_sub(1)
        .min(cdf.len() - 2)
}

impl EnvironmentSampler {
    /// The sampler of `env`, or `None` when it is black (nothing to sample).
    pub fn new(env: &crate::environment::Environment) -> Option<EnvironmentSampler> {
        let (w, h) = (env.width as usize, env.height as usize);
        let lum: Vec<f32> = env
            .texels
            .iter()
            .map(|t| (0.2126 * t[0] + 0.7152 * t[1] + 0.0722 * t[2]).max(0.0))
            .collect();
        let mut weights = vec![0.0f64; w * h];
        for y in 0..h {
            let sin = ((y as f64 + 0.5) / h as f64 * std::f64::consts::PI).sin();
            for x in 0..w {
                let mut m = 0.0f32;
                for dy in -1i64..=1 {
                    let yy = (y as i64 + dy).clamp(0, h as i64 - 1) as usize;
                    for dx in -1i64..=1 {
                        let xx = (x as i64 + dx).rem_euclid(w as i64) as usize;
                        m = m.max(lum[yy * w + xx]);
                    }
                }
                weights[y * w + x] = m as f64 * sin;
            }
        }
        let total: f64 = weights.iter().sum();
        if !(total > 0.0 && total.is_finite()) {
            return None;
        }
        let mut marginal = Vec::with_capacity(h + 1);
        let mut conditional = Vec::with_capacity(h * (w + 1));
        let mut acc = 0.0f64;
        marginal.push(0.0);
        for y in 0..h {
            let row = &weights[y * w..(y + 1) * w];
            let row_total: f64 = row.iter().sum();
            let mut r = 0.0f64;
            conditional.push(0.0);
            for (x, v) in row.iter().enumerate() {
                r += if row_total > 0.0 { *v } else { 1.0 };
                let end = if row_total > 0.0 { row_total } else { w as f64 };
                conditional.push(if x + 1 == w { 1.0 } else { (r / end) as f32 });
            }
            acc += row_total;
            marginal.push(if y + 1 == h {
                1.0
            } else {
                (acc / total) as f32
            });
        }
        let mean = total / (w * h) as f64;
        let texel_pdf = weights.iter().map(|v| (v / mean) as f32).collect();
        Some(EnvironmentSampler {
            width: env.width,
            height: env.height,
            marginal,
            conditional,
            texel_pdf,
        })
    }

    /// A unit direction and its density per steradian, from two uniform numbers.
    pub fn sample(&self, u1: f32, u2: f32) -> (Vec3, f32) {
        let (w, h) = (self.width as usize, self.height as usize);
        let y = cdf_index(&self.marginal, u1);
        let (m0, m1) = (self.marginal[y], self.marginal[y + 1]);
        let dy = ((u1 - m0) / (m1 - m0).max(1e-12)).clamp(0.0, 1.0);
        let row = &self.conditional[y * (w + 1)..(y + 1) * (w + 1)];
        let x = cdf_index(row, u2);
        let (c0, c1) = (row[x], row[x + 1]);
        let dx = ((u2 - c0) / (c1 - c0).max(1e-12)).clamp(0.0, 1.0);
        let u = (x as f32 + dx) / w as f32;
        let v = (y as f32 + dy) / h as f32;
        let (theta, phi) = (v * PI, (u - 0.5) * 2.0 * PI);
        let sin = theta.sin();
        let d = Vec3::new(sin * phi.cos(), theta.cos(), sin * phi.sin());
        let pdf = if sin > 1e-6 {
            self.texel_pdf[y * w + x] / (2.0 * PI * PI * sin)
        } else {
            0.0
        };
        (d, pdf)
    }

    /// The density per steradian [`EnvironmentSampler::sample`] gives unit direction `d`.
    pub fn pdf(&self, d: Vec3) -> f32 {
        let (u, v) = crate::environment::direction_to_uv(d);
        let (w, h) = (self.width as usize, self.height as usize);
        let x = ((u * w as f32) as usize).min(w - 1);
        let y = ((v * h as f32) as usize).min(h - 1);
        let sin = (1.0 - d.y * d.y).max(0.0).sqrt();
        if sin > 1e-6 {
            self.texel_pdf[y * w + x] / (2.0 * PI * PI * sin)
        } else {
            0.0
        }
    }
}

/// The power heuristic's weight (β = 2) of a sample drawn with density `a` against a
/// strategy of density `b` (Veach 1997).
pub fn power_heuristic(a: f32, b: f32) -> f32 {
    if a.is_nan() || a <= 0.0 {
        return 0.0;
    }
    if b.is_nan() || b <= 0.0 {
        return 1.0;
    }
    if a.is_infinite() {
        return if b.is_infinite() { 0.5 } else { 1.0 };
    }
    // By the ratio, so huge densities (a near-mirror lobe) do not overflow.
    if a >= b {
        let r = b / a;
        1.0 / (1.0 + r * r)
    } else {
        let r = a / b;
        r * r / (1.0 + r * r)
    }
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

    fn sharp_sky() -> crate::environment::Environment {
        // A dim sky with a small, 1000 times brighter disc.
        let (w, h) = (128u32, 64u32);
        let sun = Vec3::new(0.3, 0.8, 0.5).normalize();
        let mut t = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let d = crate::environment::texel_direction(x, y, w, h);
                let l = if d.dot(sun) > 0.995 { 1000.0 } else { 1.0 };
                t.push([l, l, l]);
            }
        }
        crate::environment::Environment::from_texels("sharp".into(), w, h, t, 1.0)
    }

    #[test]
    fn environment_sampler_is_a_density_and_estimates_the_integral() {
        let env = sharp_sky();
        let s = EnvironmentSampler::new(&env).unwrap();
        // The density integrates to 1 over the sphere (midpoint quadrature, six points
        // per texel each way so none straddles a texel edge).
        let (nt, np) = (6 * 64, 6 * 128);
        let (mut total, mut truth) = (0.0f64, 0.0f64);
        for i in 0..nt {
            let th = (i as f32 + 0.5) / nt as f32 * PI;
            for j in 0..np {
                let ph = ((j as f32 + 0.5) / np as f32 - 0.5) * 2.0 * PI;
                let d = Vec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin());
                let dw = (th.sin() * (PI / nt as f32) * (2.0 * PI / np as f32)) as f64;
                total += s.pdf(d) as f64 * dw;
                truth += env.radiance(d).x as f64 * dw;
            }
        }
        assert!((total - 1.0).abs() < 0.01, "{total}");
        // Sampled directions carry their density, and L / pdf estimates the integral
        // with far less spread than uniform sampling would.
        let mut r = Rng::for_sample(5, 0, 0);
        let k = 20_000;
        let (mut est, mut mismatched) = (0.0f64, 0);
        for _ in 0..k {
            let (d, pdf) = s.sample(r.next_f32(), r.next_f32());
            assert!((d.length() - 1.0).abs() < 1e-4 && pdf > 0.0);
            // Rounding may put a sample on a texel edge into the neighbour.
            if (s.pdf(d) - pdf).abs() > 1e-3 * pdf {
                mismatched += 1;
            }
            est += (env.radiance(d).x / pdf) as f64;
        }
        assert!(mismatched < k / 100, "{mismatched}");
        let est = est / k as f64;
        assert!((est - truth).abs() < 0.02 * truth, "{est} vs {truth}");
        assert!(
            EnvironmentSampler::new(&crate::environment::Environment::uniform(Vec3::ZERO, 1.0))
                .is_none()
        );
        assert_eq!(power_heuristic(1.0, 0.0), 1.0);
        assert_eq!(power_heuristic(0.0, 1.0), 0.0);
        assert!((power_heuristic(1e30, 1.0) - 1.0).abs() < 1e-6);
        assert!((power_heuristic(1.0, 1.0) - 0.5).abs() < 1e-6);
    }
}
