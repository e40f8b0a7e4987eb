//! Ground-truth CPU reference: the frame the GPU draws, ray traced.
//!
//! With no effects switched on, every pixel is what `shaders/lighting/deferred.wgsl`
//! computes at that pixel's centre — emissive, plus `diffuse_color * ambient`, plus
//! `brdf_cos(l) * irradiance` summed over the lights, no shadows — from the same
//! camera, lights, BRDF ([`crate::shading::Surface`]), material table and background,
//! so the two images compare pixel for pixel. Each effect then replaces one of the
//! GPU's approximations with the exact quantity it stands for (see [`Effects`]).
//!
//! Conventions the effects share:
//! - `ambient` is a uniform environment radiance. Under it an unoccluded diffuse point
//!   reflects exactly `diffuse_color * ambient` (a Lambert lobe of albedo
//!   `diffuse_color`); without [`Effects::reflections`] the specular lobe sees no
//!   environment, as on the GPU.
//! - Lights are reached only by next-event estimation (they are not visible to rays),
//!   emissive surfaces only by rays that hit them. A back face emits only when its
//!   material is double-sided.
//! - Materials are glTF's, evaluated by [`crate::scene::texture::evaluate`] at every
//!   hit. Camera rays pass through cut-out texels of alpha-tested materials and through
//!   back faces of single-sided ones (the G-buffer pass discards and culls those);
//!   every other ray (shadow, AO, bounce) passes through cut-outs only: both faces
//!   occlude, as both are drawn into shadow maps. A back face hit by such a ray is
//!   shaded with its normal, tangent and bitangent flipped towards the ray, as
//!   double-sided back faces are. Primary rays start at the camera's near plane.
//! - Samples that come out non-finite are dropped (counted in
//!   [`ReferenceStats::non_finite_samples`]); no NaN or infinity reaches the image.

mod integrator;
pub(crate) mod material;
pub(crate) mod sampling;

pub(crate) use integrator::camera_ray;
pub use sampling::Rng;

use crate::frame::FrameData;
use crate::hdr::HdrImage;
use crate::trace::TraceScene;
use integrator::Integrator;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// The effects the GPU core renderer leaves out. Each can be switched on alone;
/// `Effects::default()` (all off) matches the GPU.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Effects {
    /// Exact visibility of point, spot and directional lights by shadow rays.
    pub shadows: bool,
    /// Lights with `radius > 0` become spheres of that radius whose radiance gives the
    /// same intensity (`I / (pi r^2)`), sampled uniformly over their solid angle; with
    /// [`Effects::shadows`] they cast soft shadows. The light's range window and spot
    /// cone are evaluated at the sphere's centre. Unoccluded and above the horizon, a
    /// sphere irradiates exactly like the point light at its centre.
    pub area_lights: bool,
    /// Radius `r`: the ambient term becomes `diffuse_color * ambient * V(r)`, with `V`
    /// the cosine-weighted fraction of directions unoccluded within `r` (what SSAO
    /// approximates). Ignored when [`Effects::indirect_bounces`] > 0, whose paths see
    /// the occluded environment themselves.
    pub ambient_occlusion: Option<f32>,
    /// Mirror and glossy reflections: the specular lobe is importance sampled (GGX) and
    /// followed, up to [`MAX_SPECULAR_BOUNCES`]; escaping rays see `ambient`.
    pub reflections: bool,
    /// Diffuse interreflection by path tracing with next-event estimation and Russian
    /// roulette, at most this many diffuse bounces; escaping rays see `ambient`. When
    /// > 0 the constant ambient term is replaced by what the paths gather.
    pub indirect_bounces: u32,
}

/// Specular bounces a path may take when [`Effects::reflections`] is on.
pub const MAX_SPECULAR_BOUNCES: u32 = 8;

impl Effects {
    /// Whether a sample's value can depend on its random numbers.
    pub fn is_stochastic(&self) -> bool {
        self.area_lights
            || self.ambient_occlusion.is_some()
            || self.reflections
            || self.indirect_bounces > 0
    }

    /// `shadows,area,ao=0.5,reflections,gi=2` (any subset, any order); `none` or the
    /// empty string for none.
    pub fn parse(s: &str) -> Result<Effects, String> {
        let mut e = Effects::default();
        for item in s.split(',').map(str::trim).filter(|i| !i.is_empty()) {
            let (name, value) = match item.split_once('=') {
                Some((n, v)) => (n.trim(), Some(v.trim())),
                None => (item, None),
            };
            let flag = |e: &mut bool| match value {
                None => {
                    *e = true;
                    Ok(())
                }
                Some(_) => Err(format!("effect `{name}` takes no value")),
            };
            match name {
                "none" => flag(&mut true)?,
                "shadows" => flag(&mut e.shadows)?,
                "area" => flag(&mut e.area_lights)?,
                "reflections" => flag(&mut e.reflections)?,
                "ao" => {
                    let v = value.ok_or("`ao` needs a radius, e.g. ao=0.5")?;
                    let r: f32 = v
                        .parse()
                        .map_err(|_| format!("ao radius `{v}` is not a number"))?;
                    if !(r.is_finite() && r > 0.0) {
                        return Err(format!("ao radius {r} must be positive"));
                    }
                    e.ambient_occlusion = Some(r);
                }
                "gi" => {
                    let v = value.ok_or("`gi` needs a bounce count, e.g. gi=2")?;
                    e.indirect_bounces = v
                        .parse()
                        .map_err(|_| format!("gi bounces `{v}` is not a whole number"))?;
                }
                other => {
                    return Err(format!(
                        "unknown effect `{other}`; effects: shadows, area, ao=R, reflections, gi=N, none"
                    ));
                }
            }
        }
        Ok(e)
    }
}

/// The form [`Effects::parse`] reads, e.g. `shadows,ao=0.5,gi=2`, or `none`.
impl std::fmt::Display for Effects {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut items = Vec::new();
        if self.shadows {
            items.push("shadows".to_string());
        }
        if self.area_lights {
            items.push("area".to_string());
        }
        if let Some(r) = self.ambient_occlusion {
            items.push(format!("ao={r}"));
        }
        if self.reflections {
            items.push("reflections".to_string());
        }
        if self.indirect_bounces > 0 {
            items.push(format!("gi={}", self.indirect_bounces));
        }
        if items.is_empty() {
            f.write_str("none")
        } else {
            f.write_str(&items.join(","))
        }
    }
}

/// How the reference is sampled.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReferenceSettings {
    /// Samples per pixel. Without jitter and without stochastic effects every sample is
    /// the same, so one is taken whatever this says.
    pub spp: u32,
    /// With the same seed, the same image, whatever the thread count.
    pub seed: u64,
    pub effects: Effects,
    /// Jitter each sample uniformly within its pixel (a box filter: antialiasing).
    /// Off, every sample goes through the pixel centre, like the GPU's shading.
    pub pixel_jitter: bool,
    /// Replace the BRDF everywhere by an energy-conserving Lambert of albedo
    /// `base_color * (1 - metallic)` (no specular lobe, no Fresnel), for closed-form and
    /// furnace tests.
    pub diffuse_only: bool,
    /// Sample the environment map by its luminance (next-event estimation of the sky)
    /// and combine that with BRDF sampling by multiple importance sampling (power
    /// heuristic). Off, the sky is found only by BRDF-sampled rays (the same mean,
    /// more noise under a sharp sky).
    pub environment_sampling: bool,
}

impl Default for ReferenceSettings {
    fn default() -> Self {
        ReferenceSettings {
            spp: 1,
            seed: 0,
            effects: Effects::default(),
            pixel_jitter: false,
            diffuse_only: false,
            environment_sampling: true,
        }
    }
}

/// Why a reference could not be rendered.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReferenceError {
    #[error("image size {width}x{height} has no pixels")]
    ZeroSize { width: u32, height: u32 },
    #[error("image size {width}x{height} is too large")]
    TooLarge { width: u32, height: u32 },
    #[error("samples per pixel must be at least 1")]
    ZeroSpp,
    #[error("ambient occlusion radius {0} must be positive and finite")]
    AoRadius(f32),
    #[error("the camera matrices are not finite")]
    Camera,
}

/// What a render cost and what it had to guard against.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ReferenceStats {
    pub triangles: usize,
    /// Building the BVH (zero when the caller passed a built one).
    pub bvh_build: Duration,
    /// Tracing and shading, BVH build excluded.
    pub render: Duration,
    /// Samples per pixel actually taken.
    pub spp: u32,
    /// Closest-hit and any-hit queries.
    pub rays: u64,
    pub non_finite_samples: u64,
}

/// Renders the frame's pre-exposure HDR radiance on the CPU (see the module docs).
/// With `progress`, a progress bar (rows done, ETA) is drawn on stderr.
pub fn render_reference(
    frame: &FrameData,
    settings: &ReferenceSettings,
    progress: bool,
) -> Result<HdrImage, ReferenceError> {
    render_reference_with_stats(frame, settings, progress).map(|(img, _)| img)
}

/// [`render_reference`], building the BVH, with statistics.
pub fn render_reference_with_stats(
    frame: &FrameData,
    settings: &ReferenceSettings,
    progress: bool,
) -> Result<(HdrImage, ReferenceStats), ReferenceError> {
    validate(frame, settings)?;
    let scene = TraceScene::build(frame);
    let (img, mut stats) = render_reference_in(&scene, frame, settings, progress)?;
    stats.bvh_build = scene.build_time();
    Ok((img, stats))
}

/// The ambient occlusion AOV ([`crate::frame::AmbientOcclusion`]'s definition, radius
/// `r`) of every pixel at its centre, by `spp` cosine-weighted rays each, row-major;
/// 0 where no surface is seen (as `render --view ao` shows the sky).
pub fn render_ao_aov(
    scene: &TraceScene,
    frame: &FrameData,
    r: f32,
    spp: u32,
    seed: u64,
) -> Result<Vec<f32>, ReferenceError> {
    let settings = ReferenceSettings {
        spp,
        seed,
        ..ReferenceSettings::default()
    };
    validate(frame, &settings)?;
    if !(r.is_finite() && r > 0.0) {
        return Err(ReferenceError::AoRadius(r));
    }
    let integrator = Integrator::new(scene, frame, &settings);
    let width = frame.view.width as usize;
    let mut out = vec![0.0f32; width * frame.view.height as usize];
    out.par_chunks_mut(width).enumerate().for_each(|(y, row)| {
        let mut counters = integrator::Counters::default();
        for (x, v) in row.iter_mut().enumerate() {
            let pixel = (y * width + x) as u64;
            let mut rng = sampling::Rng::for_sample(seed, pixel, 0);
            *v = integrator
                .ao_aov(x as u32, y as u32, r, spp, &mut rng, &mut counters)
                .unwrap_or(0.0);
        }
    });
    Ok(out)
}

/// [`render_reference`] with a BVH built beforehand from the same frame.
pub fn render_reference_in(
    scene: &TraceScene,
    frame: &FrameData,
    settings: &ReferenceSettings,
    progress: bool,
) -> Result<(HdrImage, ReferenceStats), ReferenceError> {
    validate(frame, settings)?;
    let start = Instant::now();
    let (width, height) = (frame.view.width, frame.view.height);
    // An environment map is sampled by random directions.
    let spp =
        if settings.pixel_jitter || settings.effects.is_stochastic() || frame.environment.is_some()
        {
            settings.spp
        } else {
            1
        };
    let integrator = Integrator::new(scene, frame, settings);
    let bar = progress_bar(progress, height);
    let rays = AtomicU64::new(0);
    let dropped = AtomicU64::new(0);
    let mut img = HdrImage::new(width, height);
    img.pixels
        .par_chunks_mut(width as usize)
        .enumerate()
        .for_each(|(y, row)| {
            let mut counters = integrator::Counters::default();
            for (x, out) in row.iter_mut().enumerate() {
                let pixel = y as u64 * width as u64 + x as u64;
                let mut sum = glam::DVec3::ZERO;
                for s in 0..spp {
                    let mut rng = Rng::for_sample(settings.seed, pixel, s as u64);
                    let v = integrator.sample(x as u32, y as u32, &mut rng, &mut counters);
                    if v.is_finite() {
                        sum += v.max(glam::Vec3::ZERO).as_dvec3();
                    } else {
                        counters.non_finite += 1;
                    }
                }
                let mean = (sum / spp as f64).as_vec3();
                // f64 sums of finite f32 stay finite, but their mean may overflow f32.
                *out = if mean.is_finite() {
                    mean.to_array()
                } else {
                    counters.non_finite += 1;
                    mean.min(glam::Vec3::MAX).to_array()
                };
            }
            rays.fetch_add(counters.rays, Ordering::Relaxed);
            dropped.fetch_add(counters.non_finite, Ordering::Relaxed);
            bar.inc(1);
        });
    bar.finish_and_clear();
    Ok((
        img,
        ReferenceStats {
            triangles: scene.triangle_count(),
            bvh_build: Duration::ZERO,
            render: start.elapsed(),
            spp,
            rays: rays.into_inner(),
            non_finite_samples: dropped.into_inner(),
        },
    ))
}

/// A cube map of side `size` seen from `origin` (faces in KTX2 order, as
/// [`crate::ktx2::face_direction`] maps texels): each texel the mean radiance of
/// `settings.spp` camera rays jittered over it (starting `near` from `origin`), traced
/// with `settings.effects` through `scene` under `frame`'s lights, materials,
/// environment and ambient (its view is not used); alpha the fraction of those rays
/// that saw no geometry. What `lamplight bake` stores for a reflection probe. Texel `k`
/// draws its random numbers from `(seed, k)`: the same cube whatever the thread count.
pub fn render_cube(
    scene: &TraceScene,
    frame: &FrameData,
    settings: &ReferenceSettings,
    origin: glam::Vec3,
    size: u32,
    near: f32,
) -> Result<crate::ktx2::CubeRgba, ReferenceError> {
    if size == 0 || size > crate::ktx2::MAX_FACE {
        return Err(ReferenceError::ZeroSize {
            width: size,
            height: size,
        });
    }
    if settings.spp == 0 {
        return Err(ReferenceError::ZeroSpp);
    }
    if !origin.is_finite() {
        return Err(ReferenceError::Camera);
    }
    let integrator = Integrator::new(scene, frame, settings);
    let n = size as usize;
    let faces: [Vec<[f32; 4]>; 6] = std::array::from_fn(|face| {
        let mut texels = vec![[0.0f32; 4]; n * n];
        texels.par_chunks_mut(n).enumerate().for_each(|(y, row)| {
            let mut counters = integrator::Counters::default();
            for (x, out) in row.iter_mut().enumerate() {
                let k = ((face * n + y) * n + x) as u64;
                let mut sum = glam::DVec3::ZERO;
                let (mut sky, mut taken) = (0u32, 0u32);
                for s in 0..settings.spp {
                    let mut rng = Rng::for_sample(settings.seed, k, s as u64);
                    let (jx, jy) = (rng.next_f32(), rng.next_f32());
                    let dir = crate::ktx2::face_point_direction(
                        face,
                        (x as f32 + jx) / size as f32,
                        (y as f32 + jy) / size as f32,
                    );
                    let ray = crate::trace::Ray {
                        origin,
                        dir,
                        t_min: near,
                        t_max: f32::INFINITY,
                    };
                    let (v, saw_sky) = integrator.ray_sample(ray, &mut rng, &mut counters);
                    sky += saw_sky as u32;
                    if v.is_finite() {
                        sum += v.max(glam::Vec3::ZERO).as_dvec3();
                        taken += 1;
                    }
                }
                let mean = (sum / taken.max(1) as f64)
                    .as_vec3()
                    .min(glam::Vec3::splat(65000.0));
                *out = [mean.x, mean.y, mean.z, sky as f32 / settings.spp as f32];
            }
        });
        texels
    });
    Ok(crate::ktx2::CubeRgba { size, faces })
}

fn validate(frame: &FrameData, settings: &ReferenceSettings) -> Result<(), ReferenceError> {
    let (width, height) = (frame.view.width, frame.view.height);
    if width == 0 || height == 0 {
        return Err(ReferenceError::ZeroSize { width, height });
    }
    if (width as u64 * height as u64) > (1 << 28) {
        return Err(ReferenceError::TooLarge { width, height });
    }
    if settings.spp == 0 {
        return Err(ReferenceError::ZeroSpp);
    }
    if let Some(r) = settings.effects.ambient_occlusion
        && !(r.is_finite() && r > 0.0)
    {
        return Err(ReferenceError::AoRadius(r));
    }
    let v = &frame.view;
    if !(v.world_from_view.is_finite() && v.clip_from_view.is_finite() && v.near.is_finite()) {
        return Err(ReferenceError::Camera);
    }
    Ok(())
}

fn progress_bar(progress: bool, rows: u32) -> indicatif::ProgressBar {
    if !progress {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::with_draw_target(
        Some(rows as u64),
        indicatif::ProgressDrawTarget::stderr(),
    );
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "reference {bar:40} {pos}/{len} rows, {elapsed} elapsed, ETA {eta}",
        )
        .expect("valid template"),
    );
    bar
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn effects_parse_and_name_their_errors() {
        assert_eq!(Effects::parse("").unwrap(), Effects::default());
        assert_eq!(Effects::parse("none").unwrap(), Effects::default());
        let e = Effects::parse("shadows, area,ao=0.5,reflections,gi=2").unwrap();
        assert_eq!(
            e,
            Effects {
                shadows: true,
                area_lights: true,
                ambient_occlusion: Some(0.5),
                reflections: true,
                indirect_bounces: 2,
            }
        );
        assert!(e.is_stochastic());
        assert_eq!(e.to_string(), "shadows,area,ao=0.5,reflections,gi=2");
        assert_eq!(Effects::parse(&e.to_string()).unwrap(), e);
        assert_eq!(Effects::default().to_string(), "none");
        assert!(!Effects::parse("shadows").unwrap().is_stochastic());
        assert!(
            Effects::parse("fog")
                .unwrap_err()
                .contains("unknown effect")
        );
        assert!(Effects::parse("ao").unwrap_err().contains("radius"));
        assert!(Effects::parse("ao=-1").unwrap_err().contains("positive"));
        assert!(Effects::parse("gi=x").unwrap_err().contains("whole number"));
        assert!(
            Effects::parse("shadows=1")
                .unwrap_err()
                .contains("no value")
        );
    }
}
