//! Irradiance at a texel: direct light from the baked lights and the static emissive
//! triangles by next-event estimation with shadow rays, plus `bounces` diffuse
//! interreflections by path tracing (NEE at every vertex, Russian roulette after three
//! bounces). Samples are stratified (a jittered grid over the first direction and,
//! permuted, over the light sample) and every texel's random stream is seeded from the
//! seed and the texel's index alone, so results do not depend on threads or tiles.
//!
//! Conventions: emissive triangles emit from their front side, and from both when
//! their material is double-sided, with the emissive texture's radiance at the sampled
//! point; materials are evaluated at hits by [`crate::scene::texture::evaluate`];
//! every ray passes through alpha cut-outs; unlit surfaces absorb (their base colour
//! is not light the GPU would bounce either); a hit surface's occlusion scales the
//! light bounced on past it; rays that escape see black; spherical lights
//! (`radius > 0`) are always sampled as spheres.

use super::raster::Texel;
use crate::frame::{LightData, LightType};
use crate::reference::Rng;
use crate::reference::material::MaterialTable;
use crate::reference::sampling::{cosine_hemisphere, uniform_cone};
use crate::scene::texture;
use crate::shading::{SphereLightView, light_incidence};
use crate::trace::{Ray, TraceScene, offset_ray_origin};
use glam::{DVec3, Vec2, Vec3};
use std::f32::consts::PI;

/// Rays per texel of the inside-geometry test.
const VALIDITY_RAYS: u32 = 16;
/// A texel is invalid when at least this fraction of its test rays hit back faces.
const INVALID_BACKFACE_FRACTION: f32 = 0.25;
const RR_START: u32 = 3;
const RR_MAX_SURVIVAL: f32 = 0.95;

/// One emissive triangle of the static geometry.
#[derive(Clone, Copy, Debug)]
pub struct Emitter {
    pub v: [Vec3; 3],
    /// Unit normal of the front side (the side its vertex normals face).
    pub normal: Vec3,
    pub area: f32,
    /// The material's emissive factor: the radiance the emissive texture scales (at
    /// most this, texels being at most 1), by which emitters are picked.
    pub radiance: Vec3,
    /// Index into the material table (clamped).
    pub material: u32,
    pub double_sided: bool,
    /// `TEXCOORD_0` and `TEXCOORD_1` per corner (zero where the mesh has none).
    pub uv0: [Vec2; 3],
    pub uv1: [Vec2; 3],
}

/// What one texel's samples came to.
#[derive(Clone, Copy, Debug, Default)]
pub struct TexelResult {
    pub irradiance: [f32; 3],
    pub valid: bool,
    pub rays: u64,
}

pub struct Transport<'a> {
    pub scene: &'a TraceScene,
    pub materials: MaterialTable<'a>,
    pub lights: Vec<LightData>,
    pub emitters: Vec<Emitter>,
    /// Cumulative selection weights of `emitters` (area × luminance), last = total.
    emitter_cdf: Vec<f32>,
    pub samples: u32,
    pub bounces: u32,
    pub seed: u64,
}

fn luminance(c: Vec3) -> f32 {
    c.dot(Vec3::new(0.2126, 0.7152, 0.0722)).max(0.0)
}

/// The k-th of m×m jittered strata, or a plain random point past the grid.
fn stratum(k: u32, m: u32, rng: &mut Rng) -> (f32, f32) {
    let (j1, j2) = (rng.next_f32(), rng.next_f32());
    if k < m * m {
        (
            ((k % m) as f32 + j1) / m as f32,
            ((k / m) as f32 + j2) / m as f32,
        )
    } else {
        (j1, j2)
    }
}

fn gcd(a: u32, b: u32) -> u32 {
    if b == 0 { a } else { gcd(b, a % b) }
}

impl<'a> Transport<'a> {
    pub fn new(
        scene: &'a TraceScene,
        materials: MaterialTable<'a>,
        lights: Vec<LightData>,
        emitters: Vec<Emitter>,
        samples: u32,
        bounces: u32,
        seed: u64,
    ) -> Transport<'a> {
        let mut acc = 0.0f32;
        let emitter_cdf = emitters
            .iter()
            .map(|e| {
                acc += e.area * luminance(e.radiance);
                acc
            })
            .collect();
        Transport {
            scene,
            materials,
            lights,
            emitters,
            emitter_cdf,
            samples,
            bounces,
            seed,
        }
    }

    /// All samples of one texel; `index` is its place in the bake's texel order.
    pub fn texel(&self, t: &Texel, index: u64) -> TexelResult {
        let mut rays = 0u64;
        let valid = self.is_valid(t, index, &mut rays);
        let n = self.samples.max(1);
        let m = (n as f64).sqrt() as u32;
        let mm = m * m;
        // A multiplier coprime to m*m permutes the light strata against the direction's.
        let mult = [7919u32, 104_729, 1_299_709, 1]
            .into_iter()
            .find(|&p| gcd(p % mm.max(1), mm.max(1)) == 1 || mm <= 1)
            .unwrap_or(1);
        let mut sum = DVec3::ZERO;
        for s in 0..n {
            let mut rng = Rng::for_sample(self.seed, index, s as u64);
            let dir_u = stratum(s, m, &mut rng);
            let light_k = if s < mm {
                ((s as u64 * mult as u64) % mm as u64) as u32
            } else {
                s
            };
            let light_u = stratum(light_k, m, &mut rng);
            let mut e = self.direct(
                t.position,
                t.normal,
                t.geometric_normal,
                light_u,
                &mut rng,
                &mut rays,
            );
            if self.bounces > 0 {
                e += self.indirect(t, dir_u, &mut rng, &mut rays);
            }
            if e.is_finite() {
                sum += e.max(Vec3::ZERO).as_dvec3();
            }
        }
        let mean = (sum / n as f64).as_vec3();
        TexelResult {
            irradiance: mean.min(Vec3::splat(f32::MAX)).to_array(),
            valid,
            rays,
        }
    }

    /// Inside-geometry test: stratified hemisphere rays that mostly meet back faces
    /// mean the texel lies inside something (or under an intersecting object).
    fn is_valid(&self, t: &Texel, index: u64, rays: &mut u64) -> bool {
        let mut rng = Rng::for_sample(self.seed ^ 0x05ee_d0f1_a11d, index, u64::MAX);
        let o = offset_ray_origin(t.position, t.geometric_normal);
        let mut back = 0;
        for k in 0..VALIDITY_RAYS {
            let (u1, u2) = stratum(k, 4, &mut rng);
            let d = cosine_hemisphere(t.normal, u1, u2);
            if d.dot(t.geometric_normal) <= 0.0 {
                continue;
            }
            *rays += 1;
            let ray = Ray::new(o, d);
            if let Some(hit) = self
                .scene
                .intersect_with(&ray, &self.materials.secondary_filter())
                && !self.scene.surface(&ray, &hit).front_face
            {
                back += 1;
            }
        }
        (back as f32) < INVALID_BACKFACE_FRACTION * VALIDITY_RAYS as f32
    }

    /// Irradiance from every source at `p` (normal `n`, geometric normal `ng` on the
    /// same side).
    fn direct(
        &self,
        p: Vec3,
        n: Vec3,
        ng: Vec3,
        u: (f32, f32),
        rng: &mut Rng,
        rays: &mut u64,
    ) -> Vec3 {
        let o = offset_ray_origin(p, ng);
        let mut e = Vec3::ZERO;
        for light in &self.lights {
            if light.ty != LightType::Directional {
                let d = light.position - p;
                if d.dot(d).partial_cmp(&(light.range * light.range))
                    != Some(std::cmp::Ordering::Less)
                {
                    continue;
                }
            }
            if light.radius > 0.0 && light.ty != LightType::Directional {
                e += self.sphere(light, p, n, ng, o, u, rays);
                continue;
            }
            let (l, irr) = light_incidence(light, p);
            let cos = n.dot(l);
            if irr == Vec3::ZERO || cos <= 0.0 || ng.dot(l) <= 0.0 {
                continue;
            }
            let shadow = match light.ty {
                LightType::Directional => Ray::new(o, l),
                _ => Ray::new(o, light.position - o).with_t_max(1.0),
            };
            *rays += 1;
            if !self
                .scene
                .occluded_with(&shadow, &self.materials.secondary_filter())
            {
                e += irr * cos;
            }
        }
        if let Some(&total) = self.emitter_cdf.last()
            && total > 0.0
        {
            e += self.emissive(p, n, ng, o, total, u, rng, rays);
        }
        e
    }

    #[allow(clippy::too_many_arguments)]
    fn sphere(
        &self,
        light: &LightData,
        p: Vec3,
        n: Vec3,
        ng: Vec3,
        o: Vec3,
        u: (f32, f32),
        rays: &mut u64,
    ) -> Vec3 {
        let Some(sl) = SphereLightView::new(light, p) else {
            return Vec3::ZERO;
        };
        if sl.inside() {
            return sl.emitted * PI;
        }
        let one_minus_cos_max = sl.one_minus_cos_max();
        let l = uniform_cone(sl.axis, one_minus_cos_max, u.0, u.1);
        let cos = n.dot(l);
        if cos <= 0.0 || ng.dot(l) <= 0.0 {
            return Vec3::ZERO;
        }
        *rays += 1;
        if self.scene.occluded_with(
            &Ray::new(o, l).with_t_max(sl.hit_distance(l).max(0.0)),
            &self.materials.secondary_filter(),
        ) {
            return Vec3::ZERO;
        }
        sl.emitted * cos * (2.0 * PI * one_minus_cos_max)
    }

    #[allow(clippy::too_many_arguments)]
    fn emissive(
        &self,
        p: Vec3,
        n: Vec3,
        ng: Vec3,
        o: Vec3,
        total: f32,
        u: (f32, f32),
        rng: &mut Rng,
        rays: &mut u64,
    ) -> Vec3 {
        let pick = rng.next_f32() * total;
        let i = self
            .emitter_cdf
            .partition_point(|&c| c <= pick)
            .min(self.emitters.len() - 1);
        let em = &self.emitters[i];
        let weight = em.area * luminance(em.radiance);
        if weight <= 0.0 {
            return Vec3::ZERO;
        }
        let su = u.0.sqrt();
        let (b1, b2) = (u.1 * su, 1.0 - su);
        let q = em.v[0] * (1.0 - b1 - b2) + em.v[1] * b1 + em.v[2] * b2;
        let d = q - p;
        let dist2 = d.length_squared();
        if dist2 <= 0.0 {
            return Vec3::ZERO;
        }
        let l = d / dist2.sqrt();
        let cos_x = n.dot(l);
        let facing = -em.normal.dot(l);
        let front = facing > 0.0;
        let cos_y = if em.double_sided {
            facing.abs()
        } else {
            facing
        };
        if cos_x <= 0.0 || cos_y <= 0.0 || ng.dot(l) <= 0.0 {
            return Vec3::ZERO;
        }
        let b0 = 1.0 - b1 - b2;
        let uv0 = em.uv0[0] * b0 + em.uv0[1] * b1 + em.uv0[2] * b2;
        let uv1 = em.uv1[0] * b0 + em.uv1[1] * b1 + em.uv1[2] * b2;
        let m = self.materials.get(em.material);
        let textures = self.materials.textures();
        if texture::is_cut_out(m, textures, uv0, uv1) {
            return Vec3::ZERO;
        }
        // Only the emission matters here: the normal is not looked at.
        let emitted = texture::evaluate(m, textures, uv0, uv1, em.normal, None, front).emissive;
        if emitted == Vec3::ZERO {
            return Vec3::ZERO;
        }
        *rays += 1;
        if self.scene.occluded_with(
            &Ray::new(o, q - o).with_t_max(1.0 - 1e-4),
            &self.materials.secondary_filter(),
        ) {
            return Vec3::ZERO;
        }
        // pdf (area measure) = weight / total / area.
        emitted * (cos_x * cos_y / dist2) * (total / luminance(em.radiance))
    }

    /// Light arriving after one or more diffuse bounces.
    fn indirect(&self, t: &Texel, u: (f32, f32), rng: &mut Rng, rays: &mut u64) -> Vec3 {
        let mut dir = cosine_hemisphere(t.normal, u.0, u.1);
        if dir.dot(t.geometric_normal) <= 0.0 {
            return Vec3::ZERO;
        }
        let mut origin = offset_ray_origin(t.position, t.geometric_normal);
        let mut beta = Vec3::ONE;
        let mut e = Vec3::ZERO;
        for bounce in 1..=self.bounces {
            *rays += 1;
            let ray = Ray::new(origin, dir);
            let Some(hit) = self
                .scene
                .intersect_with(&ray, &self.materials.secondary_filter())
            else {
                break;
            };
            let sh = self.scene.surface(&ray, &hit);
            let m = self.materials.evaluate(&sh);
            if m.unlit {
                break;
            }
            let rho = m.base_color * (1.0 - m.metallic);
            if rho.max_element() <= 0.0 || !rho.is_finite() {
                break;
            }
            let lu = (rng.next_f32(), rng.next_f32());
            let ed = self.direct(sh.position, m.normal, sh.geometric_normal, lu, rng, rays);
            e += beta * rho * ed;
            if bounce == self.bounces {
                break;
            }
            beta *= rho * m.occlusion;
            if bounce >= RR_START {
                let q = beta.max_element().min(RR_MAX_SURVIVAL);
                if q.is_nan() || rng.next_f32() >= q {
                    break;
                }
                beta /= q;
            }
            dir = cosine_hemisphere(m.normal, rng.next_f32(), rng.next_f32());
            let ng = sh.geometric_normal;
            if dir.dot(ng) <= 0.0 {
                break;
            }
            origin = offset_ray_origin(sh.position, ng);
        }
        e
    }
}
