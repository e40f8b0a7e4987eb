//! Reflection probes baked with the lightmaps. Every probe of the scene
//! ([`crate::scene::Scene::probes`]) gets a cube map of [`CAPTURE_SIZE`]² faces seen
//! from its centre, traced on the CPU by the reference integrator
//! ([`crate::reference::render_cube`]: ray-traced reflections and, by default, shadows
//! and diffuse interreflection, so it carries light a run-time capture leaves out) over
//! the bake's static instances, lit by every light of the scene as it stands and the
//! environment given to the bake (else the view's default ambient). It is stored as
//! radiance before prefiltering (KTX2 `R16G16B16A16_SFLOAT`, mip 0; alpha the fraction
//! of a texel's rays that saw the sky) beside the atlases, named by content hash and
//! listed in the manifest with its SHA-256; at run time the renderer prefilters it as
//! it prefilters a capture. The farm path (`bake --tile` + `bake-merge`) bakes the
//! probes in the merge, with the default [`ProbeBakeSettings`].

use super::manifest::{ProbeEntry, ProbeSettingsEntry};
use crate::environment::Environment;
use crate::frame::{BakedProbeCube, FrameData, ViewSettings};
use crate::ktx2::CubeRgba;
use crate::probes::{CAPTURE_SIZE, ReflectionProbe};
use crate::reference::{Effects, ReferenceSettings};
use crate::scene::Scene;
use crate::trace::TraceScene;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// Near distance of a baked probe's rays (the run-time capture's near plane).
pub const PROBE_NEAR: f32 = 0.02;

/// How reflection probes are baked.
#[derive(Clone, Debug, PartialEq)]
pub struct ProbeBakeSettings {
    /// Rays per cube texel; 0 bakes no probes (the run time captures them).
    pub samples: u32,
    /// What the rays trace ([`Effects`]); reflections are always on.
    pub effects: Effects,
    /// The sky the probes see; `None`: the view's default uniform ambient.
    pub environment: Option<Arc<Environment>>,
}

impl Default for ProbeBakeSettings {
    /// 64 rays per texel, shadows, reflections and two diffuse bounces, no environment.
    fn default() -> Self {
        ProbeBakeSettings {
            samples: 64,
            effects: Effects {
                shadows: true,
                reflections: true,
                indirect_bounces: 2,
                ..Effects::default()
            },
            environment: None,
        }
    }
}

impl ProbeBakeSettings {
    /// The manifest's record (hashed into the bake's input hash), `None` when no probe
    /// is baked.
    pub fn entry(&self) -> Option<ProbeSettingsEntry> {
        (self.samples > 0).then(|| ProbeSettingsEntry {
            samples: self.samples,
            effects: self.effects().to_string(),
            face_size: CAPTURE_SIZE,
            environment: self
                .environment
                .as_deref()
                .map(|e| format!("{} sha256:{}", e.source, environment_hash(e))),
        })
    }

    fn effects(&self) -> Effects {
        Effects {
            reflections: true,
            ..self.effects
        }
    }
}

/// SHA-256 of an environment's size, intensity and texels.
pub fn environment_hash(e: &Environment) -> String {
    let mut h = Sha256::new();
    h.update(e.width.to_le_bytes());
    h.update(e.height.to_le_bytes());
    h.update(e.intensity.to_bits().to_le_bytes());
    for t in &e.texels {
        for c in t {
            h.update(c.to_bits().to_le_bytes());
        }
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

/// Why a baked probe cube cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ProbeFileError {
    #[error("baked probe `{probe}`: {path} is missing or unreadable: {reason}")]
    Missing {
        probe: String,
        path: PathBuf,
        reason: String,
    },
    #[error(
        "baked probe `{probe}`: {path} does not match the manifest's hash (sha256 {found}, the manifest says {expected}): damaged or replaced; bake again"
    )]
    HashMismatch {
        probe: String,
        path: PathBuf,
        expected: String,
        found: String,
    },
    #[error("baked probe `{probe}`: {path} is not a usable KTX2 cube: {source}")]
    Corrupt {
        probe: String,
        path: PathBuf,
        source: crate::ktx2::Ktx2Error,
    },
    #[error(
        "baked probe `{probe}`: {path} has {found}x{found} faces, the manifest says {listed} and this build captures and shades {expected}x{expected}; bake again"
    )]
    FaceSize {
        probe: String,
        path: PathBuf,
        found: u32,
        listed: u32,
        expected: u32,
    },
    #[error("baked probe `{probe}`: {path} is {format:?}, baked probes are RGBA16F")]
    Format {
        probe: String,
        path: PathBuf,
        format: crate::ktx2::CubeFormat,
    },
    #[error("baked probe `{probe}`: {path} holds a non-finite or negative texel")]
    BadTexel { probe: String, path: PathBuf },
}

/// One baked probe: its manifest entry (hash not yet filled in) and cube.
#[derive(Clone, Debug)]
pub struct BakedProbe {
    pub entry: ProbeEntry,
    pub cube: CubeRgba,
}

/// File name of a probe's cube: by the bake's input hash and the probe's index.
pub fn probe_file(hash: &str, i: usize) -> String {
    format!("probe-{}-{i}.ktx2", &hash[..12])
}

/// Bakes every probe of `scene` seen over the instances `statics` (see the module
/// docs); `seed` as the lightmaps'. Empty with `samples` 0 or no probes.
pub fn bake_probes(
    scene: &Scene,
    trace: &TraceScene,
    statics: &[usize],
    settings: &ProbeBakeSettings,
    seed: u64,
    input_hash: &str,
    progress: bool,
) -> Vec<BakedProbe> {
    if settings.samples == 0 || scene.probes.is_empty() {
        return Vec::new();
    }
    let mut frame =
        FrameData::from_scene(scene, CAPTURE_SIZE, CAPTURE_SIZE, ViewSettings::default())
            .with_environment(settings.environment.clone());
    // The instances in `trace`'s order (it holds the statics only).
    frame.instances = Arc::new(
        statics
            .iter()
            .map(|&i| frame.instances[i].clone())
            .collect(),
    );
    let reference = ReferenceSettings {
        spp: settings.samples,
        seed,
        effects: settings.effects(),
        ..ReferenceSettings::default()
    };
    let mut out = Vec::new();
    for (i, p) in scene.probes.iter().enumerate() {
        if p.validate().is_err() {
            continue;
        }
        let start = Instant::now();
        if progress {
            eprintln!(
                "baking probe `{}` ({} of {}): 6 x {CAPTURE_SIZE}² texels, {} rays each, {}",
                p.name,
                i + 1,
                scene.probes.len(),
                settings.samples,
                reference.effects
            );
        }
        let Ok(cube) = crate::reference::render_cube(
            trace,
            &frame,
            &ReferenceSettings {
                seed: seed ^ (i as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15),
                ..reference
            },
            p.position,
            CAPTURE_SIZE,
            PROBE_NEAR,
        ) else {
            continue;
        };
        out.push(BakedProbe {
            entry: ProbeEntry {
                name: p.name.clone(),
                position: p.position.to_array(),
                file: probe_file(input_hash, i),
                face_size: CAPTURE_SIZE,
                sha256: String::new(),
                seconds: start.elapsed().as_secs_f64(),
            },
            cube,
        });
    }
    out
}

/// Hashes the scene's probes for the input hash (name, position, shapes).
pub(crate) fn hash_probes(h: &mut Sha256, probes: &[ReflectionProbe]) {
    for p in probes {
        h.update(
            format!(
                "{}|{:?}|{:?}|{:?}",
                p.name,
                p.position.to_array(),
                p.proxy,
                p.influence
            )
            .as_bytes(),
        );
    }
}

/// Reads and checks one baked probe's cube: present, its bytes' SHA-256 the manifest's,
/// a valid RGBA16F KTX2 cube of [`CAPTURE_SIZE`]² faces with finite, non-negative
/// texels.
pub fn load_probe(dir: &Path, e: &ProbeEntry) -> Result<BakedProbeCube, ProbeFileError> {
    let path = dir.join(&e.file);
    let probe = e.name.clone();
    let bytes = std::fs::read(&path).map_err(|err| ProbeFileError::Missing {
        probe: probe.clone(),
        path: path.clone(),
        reason: err.to_string(),
    })?;
    let found = super::sha256_hex(&bytes);
    if found != e.sha256 {
        return Err(ProbeFileError::HashMismatch {
            probe,
            path,
            expected: e.sha256.clone(),
            found,
        });
    }
    let (cube, _, format) =
        crate::ktx2::parse_rgba(&bytes).map_err(|source| ProbeFileError::Corrupt {
            probe: probe.clone(),
            path: path.clone(),
            source,
        })?;
    if format != crate::ktx2::CubeFormat::Rgba16f {
        return Err(ProbeFileError::Format {
            probe,
            path,
            format,
        });
    }
    if cube.size != CAPTURE_SIZE || e.face_size != CAPTURE_SIZE {
        return Err(ProbeFileError::FaceSize {
            probe,
            path,
            found: cube.size,
            listed: e.face_size,
            expected: CAPTURE_SIZE,
        });
    }
    let mut texels = Vec::with_capacity(6 * 4 * (cube.size * cube.size) as usize);
    for face in &cube.faces {
        for t in face {
            if !t.iter().all(|c| c.is_finite() && *c >= 0.0) {
                return Err(ProbeFileError::BadTexel { probe, path });
            }
            texels.extend(t.map(crate::render::scene_gpu::f16_bits));
        }
    }
    Ok(BakedProbeCube {
        name: e.name.clone(),
        position: glam::Vec3::from(e.position),
        size: cube.size,
        texels: Arc::new(texels),
        file: e.file.clone(),
    })
}
