//! Environment lighting, CPU side: an equirectangular HDR image (`.hdr` or `.exr`) as the
//! sky and as image-based light. Loading validates and sanitises it (typed errors, clamped
//! non-finite texels); this module also projects it onto nine spherical-harmonic
//! coefficients (the diffuse irradiance), builds the mip chain the GPU prefilter reads,
//! computes the split-sum BRDF table, and looks radiance up by direction for the CPU
//! reference. The GPU side is `render::passes::environment`.
//!
//! Directions map to the image as `shaders/common/environment.wgsl` does: +Y is up (the
//! top row), `u = atan2(d.z, d.x) / 2π + 1/2`, `v = acos(d.y) / π`.

use glam::Vec3;
use std::f32::consts::PI;
use std::path::Path;
use std::sync::Arc;

/// The largest equirect width accepted (the GPU's 2D texture limit on every adapter).
pub const MAX_WIDTH: u32 = 8192;
/// Texels brighter than this are clamped to it: the GPU stores the map as f16.
pub const MAX_RADIANCE: f32 = 65_000.0;

/// Why an environment could not be used.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EnvironmentError {
    #[error("environment {path}: cannot read it: {reason}")]
    Read { path: String, reason: String },
    #[error(
        "environment {path}: an equirectangular map must be twice as wide as high, this one is {width}x{height}"
    )]
    NotEquirect {
        path: String,
        width: u32,
        height: u32,
    },
    #[error("environment {path}: {width}x{height} is larger than {MAX_WIDTH}x{}", MAX_WIDTH / 2)]
    TooLarge {
        path: String,
        width: u32,
        height: u32,
    },
    #[error("environment {path}: KTX2 cube map: {source}")]
    Ktx2 {
        path: String,
        source: crate::ktx2::Ktx2Error,
    },
    #[error("environment {path}: unsupported file type (use .hdr or .exr, or a .ktx2 cube map)")]
    UnsupportedType { path: String },
    #[error("environment intensity {0} must be finite and >= 0")]
    BadIntensity(f32),
}

/// An equirectangular environment map: linear radiance, row-major, top row (+Y) first.
#[derive(Clone, Debug, PartialEq)]
pub struct Environment {
    /// Where it came from (a path, or a description of a generated map).
    pub source: String,
    pub width: u32,
    pub height: u32,
    pub texels: Vec<[f32; 3]>,
    /// Multiplies every texel wherever the environment is used (sky, light, reference).
    pub intensity: f32,
    /// Multiple-scattering energy compensation of the specular image-based light.
    pub compensation: bool,
    /// Texels that were NaN, infinite, negative or above [`MAX_RADIANCE`], now clamped.
    pub clamped_texels: u64,
    /// Distinguishes environments for the renderer's cache (bumped per construction).
    pub id: u64,
}

fn next_id() -> u64 {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

impl Environment {
    /// Reads `path` (`.hdr` Radiance RGBE or `.exr`), checks it is a 2:1 equirect and
    /// clamps non-finite or negative texels (counted in `clamped_texels`; see
    /// [`Environment::warnings`]). A `.ktx2` cube map (RGB9E5 or RGBA16F, see
    /// [`crate::ktx2`]) is checked and resampled to a 4n×2n equirect.
    pub fn load(path: &Path, intensity: f32) -> Result<Environment, EnvironmentError> {
        let p = path.display().to_string();
        check_intensity(intensity)?;
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        let read_err = |reason: String| EnvironmentError::Read {
            path: p.clone(),
            reason,
        };
        let format = match ext.as_deref() {
            Some("hdr") => image::ImageFormat::Hdr,
            Some("exr") => image::ImageFormat::OpenExr,
            Some("ktx2") => {
                let bytes = std::fs::read(path).map_err(|e| read_err(e.to_string()))?;
                return Environment::from_ktx2(p, &bytes, intensity);
            }
            _ => return Err(EnvironmentError::UnsupportedType { path: p }),
        };
        let bytes = std::fs::read(path).map_err(|e| read_err(e.to_string()))?;
        let img = image::load_from_memory_with_format(&bytes, format)
            .map_err(|e| read_err(e.to_string()))?;
        let (width, height) = (img.width(), img.height());
        if width == 0 || height == 0 || width != 2 * height {
            return Err(EnvironmentError::NotEquirect {
                path: p,
                width,
                height,
            });
        }
        if width > MAX_WIDTH {
            return Err(EnvironmentError::TooLarge {
                path: p,
                width,
                height,
            });
        }
        let texels: Vec<[f32; 3]> = img.to_rgb32f().pixels().map(|px| px.0).collect();
        Ok(Environment::from_texels(
            p, width, height, texels, intensity,
        ))
    }

    /// An environment from the bytes of a KTX2 cube map (`source` names it in errors).
    pub fn from_ktx2(
        source: String,
        bytes: &[u8],
        intensity: f32,
    ) -> Result<Environment, EnvironmentError> {
        check_intensity(intensity)?;
        let (cube, _levels, _format) =
            crate::ktx2::parse(bytes).map_err(|e| EnvironmentError::Ktx2 {
                path: source.clone(),
                source: e,
            })?;
        let (w, h, texels) = crate::ktx2::equirect_from_cube(&cube);
        Ok(Environment::from_texels(source, w, h, texels, intensity))
    }

    /// An environment from texels (clamped as [`Environment::load`] clamps them).
    pub fn from_texels(
        source: String,
        width: u32,
        height: u32,
        mut texels: Vec<[f32; 3]>,
        intensity: f32,
    ) -> Environment {
        let mut clamped = 0;
        for t in &mut texels {
            for c in t.iter_mut() {
                let v = if c.is_nan() || *c < 0.0 {
                    0.0
                } else {
                    c.min(MAX_RADIANCE)
                };
                if v != *c {
                    clamped += 1;
                    *c = v;
                }
            }
        }
        Environment {
            source,
            width,
            height,
            texels,
            intensity: if intensity.is_finite() {
                intensity.max(0.0)
            } else {
                0.0
            },
            compensation: true,
            clamped_texels: clamped,
            id: next_id(),
        }
    }

    /// The same radiance in every direction (the furnace test's environment).
    pub fn uniform(radiance: Vec3, intensity: f32) -> Environment {
        let (w, h) = (64, 32);
        Environment::from_texels(
            format!("uniform {radiance}"),
            w,
            h,
            vec![radiance.to_array(); (w * h) as usize],
            intensity,
        )
    }

    /// `self` with multiple-scattering compensation on or off.
    pub fn with_compensation(mut self, on: bool) -> Environment {
        self.compensation = on;
        self.id = next_id();
        self
    }

    pub fn shared(self) -> Arc<Environment> {
        Arc::new(self)
    }

    /// What loading changed, for the user to see.
    pub fn warnings(&self) -> Vec<String> {
        if self.clamped_texels == 0 {
            return Vec::new();
        }
        vec![format!(
            "environment {}: {} texel channels were NaN, infinite, negative or above {MAX_RADIANCE}; clamped",
            self.source, self.clamped_texels
        )]
    }

    fn texel(&self, x: u32, y: u32) -> Vec3 {
        Vec3::from(self.texels[(y * self.width + x) as usize])
    }

    /// Radiance (times the intensity) arriving from direction `d` (unit), bilinearly
    /// filtered, wrapping around in longitude.
    pub fn radiance(&self, d: Vec3) -> Vec3 {
        self.texel_radiance(d) * self.intensity
    }

    /// [`Environment::radiance`] without the intensity.
    pub fn texel_radiance(&self, d: Vec3) -> Vec3 {
        let (u, v) = direction_to_uv(d);
        let fx = u * self.width as f32 - 0.5;
        let fy = (v * self.height as f32 - 0.5).clamp(0.0, self.height as f32 - 1.0);
        let (x0, y0) = (fx.floor(), fy.floor());
        let (tx, ty) = (fx - x0, fy - y0);
        let w = self.width as i64;
        let xa = (x0 as i64).rem_euclid(w) as u32;
        let xb = (x0 as i64 + 1).rem_euclid(w) as u32;
        let ya = y0 as u32;
        let yb = (ya + 1).min(self.height - 1);
        let top = self.texel(xa, ya).lerp(self.texel(xb, ya), tx);
        let bottom = self.texel(xa, yb).lerp(self.texel(xb, yb), tx);
        top.lerp(bottom, ty)
    }

    /// Irradiance SH9 (Ramamoorthi & Hanrahan 2001), already convolved with the clamped
    /// cosine and divided by π: evaluated at a normal (`sh9_eval`), it gives the
    /// radiance a white Lambertian surface reflects, E/π. Includes the intensity.
    pub fn irradiance_sh9(&self) -> [Vec3; 9] {
        let mut c = [Vec3::ZERO; 9];
        let (w, h) = (self.width as f32, self.height as f32);
        for y in 0..self.height {
            let theta = (y as f32 + 0.5) / h * PI;
            let d_omega = (2.0 * PI / w) * (PI / h) * theta.sin();
            for x in 0..self.width {
                let d = texel_direction(x, y, self.width, self.height);
                let l = self.texel(x, y) * d_omega;
                for (ci, b) in c.iter_mut().zip(sh9_basis(d)) {
                    *ci += l * b;
                }
            }
        }
        // Cosine-lobe convolution A_l (π, 2π/3, π/4), then / π.
        let a = [
            1.0,
            2.0 / 3.0,
            2.0 / 3.0,
            2.0 / 3.0,
            0.25,
            0.25,
            0.25,
            0.25,
            0.25,
        ];
        for (ci, a) in c.iter_mut().zip(a) {
            *ci *= a * self.intensity;
        }
        c
    }

    /// The mip chain of the map, level 0 first, each level half the last (rounded down,
    /// at least 1) by a box filter: what the GPU prefilter's filtered importance
    /// sampling reads.
    pub fn mip_chain(&self) -> Vec<(u32, u32, Vec<[f32; 3]>)> {
        let mut levels = vec![(self.width, self.height, self.texels.clone())];
        loop {
            let (w, h, src) = levels.last().expect("level 0");
            if *w == 1 && *h == 1 {
                break;
            }
            let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
            let mut out = vec![[0.0f32; 3]; (nw * nh) as usize];
            for y in 0..nh {
                for x in 0..nw {
                    let mut sum = Vec3::ZERO;
                    let mut n = 0.0;
                    for (sx, sy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                        let (px, py) = ((2 * x + sx).min(w - 1), (2 * y + sy).min(h - 1));
                        sum += Vec3::from(src[(py * w + px) as usize]);
                        n += 1.0;
                    }
                    out[(y * nw + x) as usize] = (sum / n).to_array();
                }
            }
            levels.push((nw, nh, out));
        }
        levels
    }
}

fn check_intensity(intensity: f32) -> Result<(), EnvironmentError> {
    if intensity.is_finite() && intensity >= 0.0 {
        Ok(())
    } else {
        Err(EnvironmentError::BadIntensity(intensity))
    }
}

/// Equirect coordinates in [0, 1]² of unit direction `d`.
pub fn direction_to_uv(d: Vec3) -> (f32, f32) {
    let u = d.z.atan2(d.x) / (2.0 * PI) + 0.5;
    let v = d.y.clamp(-1.0, 1.0).acos() / PI;
    (u, v)
}

/// The unit direction through the centre of texel (x, y) of a `w`×`h` equirect (the
/// inverse of [`direction_to_uv`]).
pub fn texel_direction(x: u32, y: u32, w: u32, h: u32) -> Vec3 {
    let theta = (y as f32 + 0.5) / h as f32 * PI;
    let phi = ((x as f32 + 0.5) / w as f32 - 0.5) * 2.0 * PI;
    Vec3::new(
        theta.sin() * phi.cos(),
        theta.cos(),
        theta.sin() * phi.sin(),
    )
}

/// The nine real SH basis functions at unit direction `d`.
pub fn sh9_basis(d: Vec3) -> [f32; 9] {
    let (x, y, z) = (d.x, d.y, d.z);
    [
        0.282_095,
        0.488_603 * y,
        0.488_603 * z,
        0.488_603 * x,
        1.092_548 * x * y,
        1.092_548 * y * z,
        0.315_392 * (3.0 * z * z - 1.0),
        1.092_548 * x * z,
        0.546_274 * (x * x - y * y),
    ]
}

/// [`Environment::irradiance_sh9`]'s coefficients evaluated at normal `n`.
pub fn sh9_eval(c: &[Vec3; 9], n: Vec3) -> Vec3 {
    c.iter().zip(sh9_basis(n)).map(|(c, b)| *c * b).sum()
}

/// Side of the split-sum BRDF table: rows by perceptual roughness, columns by n·v.
pub const BRDF_LUT_SIZE: u32 = 32;

/// The split-sum BRDF table (Karis 2013): for n·v = (x + 0.5) / size and perceptual
/// roughness = (y + 0.5) / size, the specular albedo's scale A and bias B (albedo =
/// f0·A + B) of the GPU's BRDF (GGX, height-correlated Smith, Schlick), by GGX importance
/// sampling with a fixed Hammersley set. Computed at start-up in about a millisecond.
pub fn brdf_lut() -> Vec<[f32; 2]> {
    let n = BRDF_LUT_SIZE;
    let samples = 256u32;
    let mut out = Vec::with_capacity((n * n) as usize);
    for y in 0..n {
        let roughness = ((y as f32 + 0.5) / n as f32).max(crate::shading::MIN_ROUGHNESS);
        let alpha = roughness * roughness;
        let a2 = alpha * alpha;
        for x in 0..n {
            let n_dot_v = (x as f32 + 0.5) / n as f32;
            let v = Vec3::new((1.0 - n_dot_v * n_dot_v).sqrt(), 0.0, n_dot_v);
            let (mut a, mut b) = (0.0f32, 0.0f32);
            for i in 0..samples {
                let u1 = (i as f32 + 0.5) / samples as f32;
                let u2 = (i.reverse_bits() as f64 / 4_294_967_296.0) as f32;
                let h = crate::reference::sampling::ggx_half_vector(Vec3::Z, alpha, u1, u2);
                let v_dot_h = v.dot(h);
                let l = 2.0 * v_dot_h * h - v;
                let (n_dot_l, n_dot_h) = (l.z, h.z);
                if n_dot_l <= 0.0 || n_dot_h <= 0.0 || v_dot_h <= 0.0 {
                    continue;
                }
                let vis = 0.5
                    / (n_dot_l * (n_dot_v * n_dot_v * (1.0 - a2) + a2).sqrt()
                        + n_dot_v * (n_dot_l * n_dot_l * (1.0 - a2) + a2).sqrt());
                // BRDF·cos / pdf, pdf = D·n·h / (4 v·h).
                let g = vis * 4.0 * n_dot_l * v_dot_h / n_dot_h;
                let fc = (1.0 - v_dot_h).powi(5);
                a += (1.0 - fc) * g;
                b += fc * g;
            }
            out.push([a / samples as f32, b / samples as f32]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uv_mapping_round_trips_the_poles_and_horizon() {
        assert!((direction_to_uv(Vec3::Y).1).abs() < 1e-6);
        assert!((direction_to_uv(-Vec3::Y).1 - 1.0).abs() < 1e-6);
        let (u, v) = direction_to_uv(Vec3::X);
        assert!((u - 0.5).abs() < 1e-6 && (v - 0.5).abs() < 1e-6);
    }

    #[test]
    fn sh9_of_a_uniform_environment_is_its_radiance() {
        let env = Environment::uniform(Vec3::splat(2.0), 1.5);
        let c = env.irradiance_sh9();
        for n in [Vec3::X, Vec3::Y, -Vec3::Z, Vec3::new(0.6, 0.0, 0.8)] {
            let e = sh9_eval(&c, n);
            assert!((e - Vec3::splat(3.0)).abs().max_element() < 0.01, "{e}");
        }
        // A sky bright above and dark below: up-facing normals get more.
        let mut t = vec![[0.0; 3]; 64 * 32];
        for px in &mut t[..64 * 16] {
            *px = [1.0; 3];
        }
        let c = Environment::from_texels("half".into(), 64, 32, t, 1.0).irradiance_sh9();
        let (up, down) = (sh9_eval(&c, Vec3::Y).x, sh9_eval(&c, -Vec3::Y).x);
        assert!((up - 1.0).abs() < 0.08 && down.abs() < 0.08, "{up} {down}");
    }

    #[test]
    fn brdf_lut_is_bounded_and_smooth_surfaces_reflect_almost_everything() {
        let lut = brdf_lut();
        // At grazing n.v the 256-sample estimate overshoots 1 by up to about 1 %.
        for [a, b] in &lut {
            assert!(*a >= 0.0 && *b >= 0.0 && a + b <= 1.02, "{a} {b}");
        }
        let n = BRDF_LUT_SIZE as usize;
        // Smoothest row, head-on: A + B close to 1; roughest row loses energy.
        let [a, b] = lut[n - 1];
        assert!(a + b > 0.95, "{a} {b}");
        let [a, b] = lut[(n - 1) * n + n / 2];
        assert!(a + b < 0.8, "{a} {b}");
    }

    #[test]
    fn nonfinite_texels_are_clamped_and_counted() {
        let env = Environment::from_texels(
            "t".into(),
            2,
            1,
            vec![[f32::NAN, f32::INFINITY, -1.0], [1.0, 2.0, 3.0]],
            1.0,
        );
        assert_eq!(env.clamped_texels, 3);
        assert!(
            env.texels
                .iter()
                .flatten()
                .all(|c| c.is_finite() && *c >= 0.0)
        );
        assert_eq!(env.warnings().len(), 1);
    }
}
