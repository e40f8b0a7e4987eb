//! One sample of one pixel: a camera ray, then a path whose vertices add emission,
//! next-event estimation of every light, the ambient term (or its path-traced
//! replacement) and, with reflections, the specular lobe. Materials are evaluated at
//! every vertex ([`crate::scene::texture`]): an unlit vertex adds its base colour and
//! ends the path; the material's occlusion scales the ambient term and everything the
//! path gathers past the vertex (indirect light), never direct light or emission.
//!
//! Blended (`alphaMode: BLEND`) surfaces are composited along the camera ray in ray
//! order, front to back: each adds alpha × its emission, direct light and ambient term
//! (no bounce is traced from it) to what the ray carries, and the ray goes on through
//! it with its throughput times (1 − alpha). Every other ray passes them (they cast no
//! shadow), as the GPU draws them in its transparency pass and not into shadow maps.

use super::material::{Composited, MaterialTable};
use super::sampling::{
    EnvironmentSampler, Rng, cosine_hemisphere, ggx_half_vector, power_heuristic, uniform_cone,
};
use super::{Effects, MAX_SPECULAR_BOUNCES, ReferenceSettings};
use crate::frame::{FrameData, LightData, LightType};
use crate::shading::{BACKGROUND, SphereLightView, Surface, light_incidence};
use crate::trace::{HitFilter, Ray, SurfaceHit, TraceScene, offset_ray_origin};
use glam::Vec3;
use std::cmp::Ordering;
use std::f32::consts::PI;

/// Per-thread tallies, summed once per row.
#[derive(Clone, Copy, Debug, Default)]
pub struct Counters {
    pub rays: u64,
    pub non_finite: u64,
}

/// Bounces before Russian roulette may end a path.
const RR_START: u32 = 3;
/// The largest survival probability, so paths of albedo 1 end too.
const RR_MAX_SURVIVAL: f32 = 0.95;
/// Blended layers a camera ray composites before it ignores further ones.
const MAX_BLEND_LAYERS: u32 = 64;

pub struct Integrator<'a> {
    scene: &'a TraceScene,
    frame: &'a FrameData,
    materials: MaterialTable<'a>,
    effects: Effects,
    jitter: bool,
    diffuse_only: bool,
    ambient: Vec3,
    /// The environment's luminance sampler, when [`ReferenceSettings::environment_sampling`]
    /// is on and the frame has a non-black environment.
    env_sampler: Option<EnvironmentSampler>,
}

/// The BRDF at a path vertex: the GPU's, or the Lambert of `diffuse_only`.
struct Bsdf {
    surface: Surface,
    lambert: bool,
}

impl Bsdf {
    fn eval(&self, l: Vec3) -> Vec3 {
        if self.lambert {
            let c = self.surface.n.dot(l);
            if c <= 0.0 {
                Vec3::ZERO
            } else {
                self.surface.diffuse_color * (c / PI)
            }
        } else {
            self.surface.brdf_cos(l)
        }
    }
}

impl<'a> Integrator<'a> {
    pub fn new(
        scene: &'a TraceScene,
        frame: &'a FrameData,
        settings: &ReferenceSettings,
    ) -> Integrator<'a> {
        Integrator {
            scene,
            frame,
            materials: MaterialTable::new(&frame.assets),
            effects: settings.effects,
            jitter: settings.pixel_jitter,
            diffuse_only: settings.diffuse_only,
            ambient: frame.view.settings.ambient,
            env_sampler: frame
                .environment
                .as_deref()
                .filter(|_| settings.environment_sampling)
                .and_then(EnvironmentSampler::new),
        }
    }

    fn camera_ray(&self, px: f32, py: f32) -> Ray {
        camera_ray(&self.frame.view, px, py)
    }

    pub fn sample(&self, x: u32, y: u32, rng: &mut Rng, c: &mut Counters) -> Vec3 {
        let (jx, jy) = if self.jitter {
            (rng.next_f32(), rng.next_f32())
        } else {
            (0.5, 0.5)
        };
        let ray = self.camera_ray(x as f32 + jx, y as f32 + jy);
        self.path(ray, rng, c)
    }

    /// The radiance arriving along `ray`, traced as a camera ray is (its first hit
    /// culls and discards what the G-buffer pass does), and whether that first ray saw
    /// no geometry (the sky): one sample of a cube map texel seen from the ray's origin.
    pub fn ray_sample(&self, ray: Ray, rng: &mut Rng, c: &mut Counters) -> (Vec3, bool) {
        c.rays += 1;
        let sky = self
            .scene
            .intersect_with(&ray, &self.materials.camera_filter())
            .is_none();
        (self.path(ray, rng, c), sky)
    }

    fn path(&self, mut ray: Ray, rng: &mut Rng, c: &mut Counters) -> Vec3 {
        let e = &self.effects;
        let mut radiance = Vec3::ZERO;
        let mut beta = Vec3::ONE;
        let mut diffuse_left = e.indirect_bounces;
        let mut specular_left = if e.reflections && !self.diffuse_only {
            MAX_SPECULAR_BOUNCES
        } else {
            0
        };
        let mut bounces = 0u32;
        let composited = Composited(&self.materials);
        let mut layers = 0u32;
        // The BRDF-sampling density of the ray's direction (the chosen lobe's, times
        // its probability), for MIS against sampling the environment; None for rays
        // no other strategy could have found (camera rays).
        let mut bsdf_pdf: Option<f32> = None;
        loop {
            c.rays += 1;
            // Camera rays skip what the G-buffer pass culls or discards and stop at
            // blended surfaces (until MAX_BLEND_LAYERS); later rays skip only what the
            // alpha test cuts out, and blended surfaces.
            let filter = if bounces == 0 && layers < MAX_BLEND_LAYERS {
                HitFilter {
                    cull_back_faces: true,
                    cut_out: Some(&composited),
                }
            } else if bounces == 0 {
                self.materials.camera_filter()
            } else {
                self.materials.secondary_filter()
            };
            let Some(hit) = self.scene.intersect_with(&ray, &filter) else {
                radiance += beta
                    * match &self.frame.environment {
                        Some(env) => {
                            let d = ray.dir.normalize();
                            let w = match (bsdf_pdf, &self.env_sampler) {
                                (Some(p), Some(s)) => power_heuristic(p, s.pdf(d)),
                                _ => 1.0,
                            };
                            env.radiance(d) * w
                        }
                        None if bounces == 0 => BACKGROUND,
                        None => self.ambient,
                    };
                break;
            };
            let sh = self.scene.surface(&ray, &hit);
            let m = self.materials.evaluate(&sh);
            if bounces == 0 && self.materials.get(sh.material).is_blended() {
                let alpha = m.alpha.clamp(0.0, 1.0);
                if alpha > 0.0 {
                    radiance += beta * alpha * self.blended_radiance(&m, &ray, &sh, rng, c);
                }
                beta *= 1.0 - alpha;
                layers += 1;
                ray = Ray::new(leave(&sh, ray.dir), ray.dir);
                continue;
            }
            if m.unlit {
                radiance += beta * m.base_color;
                break;
            }
            let v = -ray.dir.normalize();
            let bsdf = Bsdf {
                surface: Surface::new(m.base_color, m.metallic, m.roughness, m.normal, v),
                lambert: self.diffuse_only,
            };
            radiance += beta * m.emissive;
            radiance += beta * self.direct(&bsdf, &sh, rng, c);
            if e.indirect_bounces == 0 {
                radiance += beta * self.ambient_term(&bsdf, &m, &sh, rng, c);
            }
            if specular_left == 0
                && let Some(env) = &self.frame.environment
            {
                // The GPU's specular image-based light: the environment seen by the
                // specular lobe, unoccluded (reflections off).
                if !self.diffuse_only {
                    radiance +=
                        beta * self.specular_environment(&bsdf.surface, env, rng) * m.occlusion;
                }
            }

            // Continue along one lobe, chosen in proportion to its rough weight.
            let diffuse_w = if diffuse_left > 0 {
                luminance(bsdf.surface.diffuse_color)
            } else {
                0.0
            };
            let specular_w = if specular_left > 0 {
                let s = &bsdf.surface;
                let n_dot_v = s.n.dot(s.v).clamp(0.0, 1.0);
                luminance(s.f0 + (Vec3::ONE - s.f0) * (1.0 - n_dot_v).powi(5))
            } else {
                0.0
            };
            let total_w = diffuse_w + specular_w;
            // Also ends the path when a weight is NaN (a poisoned material).
            if total_w.is_nan() || total_w <= 0.0 {
                break;
            }
            let p_specular = specular_w / total_w;
            if let (Some(env), Some(es)) = (&self.frame.environment, &self.env_sampler) {
                // Next-event estimation of the sky for the lobes the path goes on with;
                // what it adds is indirect light, so the occlusion scales it too.
                let lobes = (1.0 - p_specular, p_specular);
                radiance += beta
                    * m.occlusion
                    * self.environment_nee(env, es, &bsdf.surface, lobes, &sh, rng, c);
            }
            let (dir, weight) = if rng.next_f32() < p_specular {
                specular_left -= 1;
                let (d, w) = sample_specular(&bsdf.surface, rng);
                bsdf_pdf = Some(p_specular * specular_pdf(&bsdf.surface, d));
                (d, w / p_specular)
            } else {
                diffuse_left -= 1;
                let d = cosine_hemisphere(m.normal, rng.next_f32(), rng.next_f32());
                bsdf_pdf = Some((1.0 - p_specular) * cosine_pdf(m.normal, d));
                (d, bsdf.surface.diffuse_color / (1.0 - p_specular))
            };
            if weight == Vec3::ZERO || !weight.is_finite() {
                break;
            }
            // The material's occlusion scales the indirect light, which is all a path
            // gathers past this vertex.
            beta *= weight * m.occlusion;
            bounces += 1;
            if bounces >= RR_START {
                let q = beta.max_element().min(RR_MAX_SURVIVAL);
                if q.is_nan() || rng.next_f32() >= q {
                    break;
                }
                beta /= q;
            }
            ray = Ray::new(leave(&sh, dir), dir);
        }
        radiance
    }

    /// What a blended surface shows before its alpha: its base colour when unlit, else
    /// emission, direct light and the ambient term (AO applied when that effect is on).
    fn blended_radiance(
        &self,
        m: &crate::scene::texture::SurfaceSample,
        ray: &Ray,
        sh: &SurfaceHit,
        rng: &mut Rng,
        c: &mut Counters,
    ) -> Vec3 {
        if m.unlit {
            return m.base_color;
        }
        let bsdf = Bsdf {
            surface: Surface::new(
                m.base_color,
                m.metallic,
                m.roughness,
                m.normal,
                -ray.dir.normalize(),
            ),
            lambert: self.diffuse_only,
        };
        m.emissive + self.direct(&bsdf, sh, rng, c) + self.ambient_term(&bsdf, m, sh, rng, c)
    }

    /// The ambient term of a vertex whose paths gather no diffuse light: the uniform
    /// `diffuse_color * ambient`, or with an environment map the environment along one
    /// cosine-sampled direction (an unbiased estimate of the diffuse irradiance the GPU
    /// takes from SH9), times the material's occlusion; AO's visibility applies when
    /// that effect is on, and with reflections on (the ray-traced ground truth) the
    /// direction must also escape the scene.
    fn ambient_term(
        &self,
        bsdf: &Bsdf,
        m: &crate::scene::texture::SurfaceSample,
        sh: &SurfaceHit,
        rng: &mut Rng,
        c: &mut Counters,
    ) -> Vec3 {
        let mut ambient = match &self.frame.environment {
            None => bsdf.surface.diffuse_color * self.ambient * m.occlusion,
            Some(_) if bsdf.surface.diffuse_color == Vec3::ZERO => Vec3::ZERO,
            Some(env) => {
                let s = &bsdf.surface;
                let n = m.normal;
                let diffuse_only = self.diffuse_only;
                // The diffuse lobe's reflectance towards the viewer for light from `d`
                // (weighted by 1 - F(v.h) as `shading::brdf`'s), unless it escapes not.
                let seen = |d: Vec3, c: &mut Counters| -> Vec3 {
                    let escapes = !self.effects.reflections || {
                        c.rays += 1;
                        !self.scene.occluded_with(
                            &Ray::new(leave(sh, d), d),
                            &self.materials.secondary_filter(),
                        )
                    };
                    if !escapes {
                        return Vec3::ZERO;
                    }
                    let h = (s.v + d).normalize_or_zero();
                    let fresnel = s.f0 + (Vec3::ONE - s.f0) * (1.0 - s.v.dot(h).max(0.0)).powi(5);
                    let weight = if diffuse_only {
                        Vec3::ONE
                    } else {
                        Vec3::ONE - fresnel
                    };
                    s.diffuse_color * weight * env.radiance(d)
                };
                let d = cosine_hemisphere(n, rng.next_f32(), rng.next_f32());
                let mut sum = match &self.env_sampler {
                    // cos / pi over the cosine density: 1.
                    None => seen(d, c),
                    Some(es) => seen(d, c) * power_heuristic(cosine_pdf(n, d), es.pdf(d)),
                };
                if let Some(es) = &self.env_sampler {
                    let (d, pdf) = es.sample(rng.next_f32(), rng.next_f32());
                    let p_cos = cosine_pdf(n, d);
                    if pdf > 0.0 && p_cos > 0.0 {
                        sum += seen(d, c) * (p_cos / pdf * power_heuristic(pdf, p_cos));
                    }
                }
                sum * m.occlusion
            }
        };
        if let Some(r) = self.effects.ambient_occlusion
            && ambient != Vec3::ZERO
        {
            ambient *= self.ao_visibility(sh, m.normal, r, rng, c);
        }
        ambient
    }

    /// The specular lobe's share of the environment, unoccluded: one GGX sample and,
    /// with the environment sampler, one environment sample, combined by the power
    /// heuristic.
    fn specular_environment(
        &self,
        s: &Surface,
        env: &crate::environment::Environment,
        rng: &mut Rng,
    ) -> Vec3 {
        let (l, w) = sample_specular(s, rng);
        let mut sum = Vec3::ZERO;
        if w != Vec3::ZERO && w.is_finite() {
            let l = l.normalize();
            let mis = self
                .env_sampler
                .as_ref()
                .map_or(1.0, |es| power_heuristic(specular_pdf(s, l), es.pdf(l)));
            sum += w * env.radiance(l) * mis;
        }
        if let Some(es) = &self.env_sampler {
            let (d, pdf) = es.sample(rng.next_f32(), rng.next_f32());
            let f = specular_brdf_cos(s, d);
            if pdf > 0.0 && f != Vec3::ZERO {
                sum += f * env.radiance(d) * (power_heuristic(pdf, specular_pdf(s, d)) / pdf);
            }
        }
        sum
    }

    /// One environment sample for the lobes a path goes on with, `(diffuse, specular)`
    /// being their selection probabilities: each lobe's reflectance, weighted by the
    /// power heuristic against that lobe's sampling (the path's escaping rays take the
    /// complementary weight), if the direction escapes the scene.
    #[allow(clippy::too_many_arguments)]
    fn environment_nee(
        &self,
        env: &crate::environment::Environment,
        es: &EnvironmentSampler,
        s: &Surface,
        (p_diffuse, p_specular): (f32, f32),
        sh: &SurfaceHit,
        rng: &mut Rng,
        c: &mut Counters,
    ) -> Vec3 {
        let (d, pdf) = es.sample(rng.next_f32(), rng.next_f32());
        if pdf <= 0.0 {
            return Vec3::ZERO;
        }
        let mut f = Vec3::ZERO;
        if p_diffuse > 0.0 {
            let p = cosine_pdf(s.n, d);
            f += s.diffuse_color * p * power_heuristic(pdf, p_diffuse * p);
        }
        if p_specular > 0.0 {
            f += specular_brdf_cos(s, d) * power_heuristic(pdf, p_specular * specular_pdf(s, d));
        }
        if f == Vec3::ZERO || !f.is_finite() {
            return Vec3::ZERO;
        }
        c.rays += 1;
        if self.scene.occluded_with(
            &Ray::new(leave(sh, d), d),
            &self.materials.secondary_filter(),
        ) {
            return Vec3::ZERO;
        }
        f * env.radiance(d) / pdf
    }

    /// Light from every light source towards the viewer at this vertex.
    fn direct(&self, bsdf: &Bsdf, sh: &SurfaceHit, rng: &mut Rng, c: &mut Counters) -> Vec3 {
        let p = sh.position;
        let mut sum = Vec3::ZERO;
        for light in self.frame.lights.iter() {
            if light.ty != LightType::Directional {
                let d = light.position - p;
                // The lighting pass's range test; the window is zero beyond it anyway.
                // NaN ranges or positions fail it too.
                if d.dot(d).partial_cmp(&(light.range * light.range)) != Some(Ordering::Less) {
                    continue;
                }
            }
            if self.effects.area_lights && light.radius > 0.0 && light.ty != LightType::Directional
            {
                sum += self.sphere_light(light, bsdf, sh, rng, c);
                continue;
            }
            let (l, irradiance) = light_incidence(light, p);
            if irradiance == Vec3::ZERO {
                continue;
            }
            let f = bsdf.eval(l);
            if f == Vec3::ZERO {
                continue;
            }
            if self.effects.shadows {
                let o = leave(sh, l);
                let shadow = match light.ty {
                    LightType::Directional => Ray::new(o, l),
                    // t in units of the vector to the light: the light is at t = 1.
                    _ => Ray::new(o, light.position - o).with_t_max(1.0),
                };
                c.rays += 1;
                if self
                    .scene
                    .occluded_with(&shadow, &self.materials.secondary_filter())
                {
                    continue;
                }
            }
            sum += f * irradiance;
        }
        sum
    }

    /// One sample of a spherical emitter, uniform over the solid angle it subtends.
    fn sphere_light(
        &self,
        light: &LightData,
        bsdf: &Bsdf,
        sh: &SurfaceHit,
        rng: &mut Rng,
        c: &mut Counters,
    ) -> Vec3 {
        let Some(sl) = SphereLightView::new(light, sh.position) else {
            return Vec3::ZERO;
        };
        let (u1, u2) = (rng.next_f32(), rng.next_f32());
        if sl.inside() {
            // Inside the emitter: it fills the hemisphere, nothing can occlude it.
            let n = bsdf.surface.n;
            let l = cosine_hemisphere(n, u1, u2);
            let cos = n.dot(l);
            if cos <= 0.0 {
                return Vec3::ZERO;
            }
            return bsdf.eval(l) * sl.emitted * (PI / cos);
        }
        let one_minus_cos_max = sl.one_minus_cos_max();
        let l = uniform_cone(sl.axis, one_minus_cos_max, u1, u2);
        let f = bsdf.eval(l);
        if f == Vec3::ZERO {
            return Vec3::ZERO;
        }
        if self.effects.shadows {
            let o = leave(sh, l);
            c.rays += 1;
            if self.scene.occluded_with(
                &Ray::new(o, l).with_t_max(sl.hit_distance(l).max(0.0)),
                &self.materials.secondary_filter(),
            ) {
                return Vec3::ZERO;
            }
        }
        f * sl.emitted * (2.0 * PI * one_minus_cos_max)
    }

    /// The ambient occlusion AOV of pixel (x, y) at its centre: the mean of `rays`
    /// [`Integrator::ao_visibility`] samples at the surface the G-buffer would hold
    /// there (its shading normal), or `None` where the camera ray meets nothing.
    pub fn ao_aov(
        &self,
        x: u32,
        y: u32,
        r: f32,
        rays: u32,
        rng: &mut Rng,
        c: &mut Counters,
    ) -> Option<f32> {
        let ray = self.camera_ray(x as f32 + 0.5, y as f32 + 0.5);
        c.rays += 1;
        let hit = self
            .scene
            .intersect_with(&ray, &self.materials.camera_filter())?;
        let sh = self.scene.surface(&ray, &hit);
        let n = self.materials.evaluate(&sh).normal;
        let seen = (0..rays)
            .map(|_| self.ao_visibility(&sh, n, r, rng, c))
            .sum::<f32>();
        Some(seen / rays.max(1) as f32)
    }

    /// One cosine-weighted ray: 1 when nothing is hit within `r`, else 0.
    fn ao_visibility(
        &self,
        sh: &SurfaceHit,
        n: Vec3,
        r: f32,
        rng: &mut Rng,
        c: &mut Counters,
    ) -> f32 {
        let d = cosine_hemisphere(n, rng.next_f32(), rng.next_f32());
        c.rays += 1;
        if self.scene.occluded_with(
            &Ray::new(leave(sh, d), d).with_t_max(r),
            &self.materials.secondary_filter(),
        ) {
            0.0
        } else {
            1.0
        }
    }
}

/// The camera ray through a point of the image (pixel units, y down), starting at
/// the near plane.
pub(crate) fn camera_ray(v: &crate::frame::ViewData, px: f32, py: f32) -> Ray {
    let ndc_x = px / v.width as f32 * 2.0 - 1.0;
    let ndc_y = 1.0 - py / v.height as f32 * 2.0;
    let dir_view = Vec3::new(
        ndc_x / v.clip_from_view.x_axis.x,
        ndc_y / v.clip_from_view.y_axis.y,
        -1.0,
    );
    // With view-space z = -1 per unit of t, t is the view depth: t_min clips at near.
    Ray {
        origin: v.position(),
        dir: v.world_from_view.transform_vector3(dir_view),
        t_min: v.near,
        t_max: f32::INFINITY,
    }
}

/// A ray origin off the surface on the side `dir` leaves to.
fn leave(sh: &SurfaceHit, dir: Vec3) -> Vec3 {
    let ng = sh.geometric_normal;
    offset_ray_origin(sh.position, if ng.dot(dir) >= 0.0 { ng } else { -ng })
}

fn luminance(c: Vec3) -> f32 {
    c.dot(Vec3::new(0.2126, 0.7152, 0.0722)).max(0.0)
}

/// The density of the path's diffuse lobe (cosine about `n`) at `l`.
fn cosine_pdf(n: Vec3, l: Vec3) -> f32 {
    n.dot(l).max(0.0) / PI
}

/// The density per steradian of [`sample_specular`]'s direction `l`:
/// `D(h) (n . h) / (4 v . h)`.
fn specular_pdf(s: &Surface, l: Vec3) -> f32 {
    let h = (s.v + l).normalize_or_zero();
    let (n_dot_h, v_dot_h) = (s.n.dot(h), s.v.dot(h));
    if n_dot_h <= 0.0 || v_dot_h <= 0.0 || s.n.dot(l) <= 0.0 {
        return 0.0;
    }
    let a2 = s.alpha * s.alpha;
    let dn = n_dot_h * n_dot_h * (a2 - 1.0) + 1.0;
    a2 / (PI * dn * dn) * n_dot_h / (4.0 * v_dot_h)
}

/// The specular term of `Surface::brdf_cos` (what [`sample_specular`]'s weight
/// estimates): `D Vis F (n . l)`.
fn specular_brdf_cos(s: &Surface, l: Vec3) -> Vec3 {
    let n_dot_l = s.n.dot(l);
    if n_dot_l <= 0.0 {
        return Vec3::ZERO;
    }
    let n_dot_v = s.n.dot(s.v).max(1e-4);
    let h = (l + s.v).normalize();
    let n_dot_h = s.n.dot(h).max(0.0);
    let v_dot_h = s.v.dot(h).max(0.0);
    let a2 = s.alpha * s.alpha;
    let dn = n_dot_h * n_dot_h * (a2 - 1.0) + 1.0;
    let d = a2 / (PI * dn * dn);
    let vis = 0.5
        / (n_dot_l * (n_dot_v * n_dot_v * (1.0 - a2) + a2).sqrt()
            + n_dot_v * (n_dot_l * n_dot_l * (1.0 - a2) + a2).sqrt());
    let f = s.f0 + (Vec3::ONE - s.f0) * (1.0 - v_dot_h).powi(5);
    d * vis * f * n_dot_l
}

/// A reflected direction, its half vector drawn with density `D(h) (n . h)`, and the weight `brdf_spec * cos / pdf = F * Vis * 4 (n.l)(v.h) / (n.h)`
/// of the same specular term `Surface::brdf_cos` has.
fn sample_specular(s: &Surface, rng: &mut Rng) -> (Vec3, Vec3) {
    let h = ggx_half_vector(s.n, s.alpha, rng.next_f32(), rng.next_f32());
    let v_dot_h = s.v.dot(h);
    if v_dot_h <= 0.0 {
        return (Vec3::ZERO, Vec3::ZERO);
    }
    let l = 2.0 * v_dot_h * h - s.v;
    let n_dot_l = s.n.dot(l);
    let n_dot_h = s.n.dot(h);
    if n_dot_l <= 0.0 || n_dot_h <= 0.0 {
        return (l, Vec3::ZERO);
    }
    let n_dot_v = s.n.dot(s.v).max(1e-4);
    let a2 = s.alpha * s.alpha;
    let vis = 0.5
        / (n_dot_l * (n_dot_v * n_dot_v * (1.0 - a2) + a2).sqrt()
            + n_dot_v * (n_dot_l * n_dot_l * (1.0 - a2) + a2).sqrt());
    let f = s.f0 + (Vec3::ONE - s.f0) * (1.0 - v_dot_h).powi(5);
    (l, f * (vis * 4.0 * n_dot_l * v_dot_h / n_dot_h))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specular_weight_estimates_the_brdf_specular_integral() {
        // Sampled estimate of the specular albedo vs quadrature of the BRDF's specular term.
        let n = Vec3::Z;
        let v = Vec3::new(0.6, 0.0, 0.8);
        for roughness in [0.3f32, 0.7] {
            let s = Surface::new(Vec3::ONE, 1.0, roughness, n, v); // metal: specular only
            let mut rng = Rng::for_sample(3, 0, 0);
            let k = 200_000;
            let est: f32 = (0..k)
                .map(|_| sample_specular(&s, &mut rng).1.x)
                .sum::<f32>()
                / k as f32;
            // Midpoint quadrature of brdf_cos over the hemisphere.
            let (nt, np) = (400, 400);
            let mut q = 0.0f64;
            for i in 0..nt {
                let th = (i as f32 + 0.5) / nt as f32 * PI / 2.0;
                for j in 0..np {
                    let ph = (j as f32 + 0.5) / np as f32 * 2.0 * PI;
                    let l = Vec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
                    q += (s.brdf_cos(l).x * th.sin()) as f64;
                }
            }
            let q = q as f32 * (PI / 2.0 / nt as f32) * (2.0 * PI / np as f32);
            assert!(
                (est - q).abs() < 0.01 * q,
                "roughness {roughness}: {est} vs {q}"
            );
        }
    }
}
