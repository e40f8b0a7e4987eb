//! The run-time side of a bake: a bake directory checked against the scene it is applied
//! to and turned into the renderer's plain [`FrameLightmaps`], plus which scene instances
//! and lights it covers.

use super::manifest::{BAKER_VERSION, UvSource};
use super::{BakeError, BakeSettings, Lightmaps, input_hash_with};
use crate::frame::{
    FrameData, FrameLightmaps, LightmapAtlas, LightmapEntry, LightmapFilter, next_generation,
};
use crate::scene::Scene;
use glam::Vec2;
use std::path::Path;
use std::sync::Arc;

/// Why lightmaps cannot be applied to a scene.
#[derive(Debug, thiserror::Error)]
pub enum LightmapError {
    /// The directory, manifest or an atlas could not be read, or an atlas is damaged.
    #[error("lightmaps: {0}")]
    Load(#[from] BakeError),
    #[error(
        "lightmaps were baked by baker version {found}, this build reads version {expected}: bake again"
    )]
    BakerVersion { found: u32, expected: u32 },
    #[error(
        "lightmaps in {dir} were baked for other inputs (manifest hash {manifest}, this scene \
         hashes to {scene} with the manifest's settings): a different scene, or the scene \
         changed since; bake again"
    )]
    SceneMismatch {
        dir: String,
        manifest: String,
        scene: String,
    },
    #[error("lightmap entry for instance {instance} ({name}) is invalid: {reason}")]
    BadEntry {
        instance: usize,
        name: String,
        reason: String,
    },
}

/// A bake, ready to light frames of the scene it was checked against.
#[derive(Clone, Debug)]
pub struct SceneLightmaps {
    pub lightmaps: Arc<FrameLightmaps>,
    /// Per scene instance: its entry in `lightmaps.entries`.
    pub entry_of_instance: Vec<Option<u32>>,
    /// Scene light indices whose light is in the lightmaps.
    pub baked_lights: Vec<usize>,
}

impl SceneLightmaps {
    /// The same lightmaps, filtered by `filter`.
    pub fn with_filter(mut self, filter: LightmapFilter) -> SceneLightmaps {
        Arc::make_mut(&mut self.lightmaps).filter = filter;
        self
    }

    /// Only the bake's reflection probes: no instance lightmapped, no light baked (to
    /// set baked probes against captured ones with nothing else changed).
    pub fn probes_only(mut self) -> SceneLightmaps {
        self.entry_of_instance.iter_mut().for_each(|e| *e = None);
        self.baked_lights.clear();
        self
    }

    /// Lights `frame` (built from the same scene by [`FrameData::from_scene`], whose
    /// instances and lights are the scene's in order) with these lightmaps.
    pub fn apply(&self, frame: FrameData) -> FrameData {
        frame.with_lightmaps(
            self.lightmaps.clone(),
            &self.entry_of_instance,
            &self.baked_lights,
        )
    }
}

/// Loads the bake in `dir` and checks it was baked from `scene`: the manifest's content
/// hash must equal the scene's under the manifest's settings.
pub fn load_frame_lightmaps(scene: &Scene, dir: &Path) -> Result<SceneLightmaps, LightmapError> {
    let lm = Lightmaps::load(dir)?;
    let m = &lm.manifest;
    if m.baker_version != BAKER_VERSION {
        return Err(LightmapError::BakerVersion {
            found: m.baker_version,
            expected: BAKER_VERSION,
        });
    }
    let settings = BakeSettings::from_entry(&m.settings)?;
    // Probes count in the hash only when the bake baked them (older manifests did not).
    let hash = input_hash_with(scene, &settings, m.probe_settings.as_ref())?;
    if hash != m.input_hash {
        return Err(LightmapError::SceneMismatch {
            dir: dir.display().to_string(),
            manifest: m.input_hash.clone(),
            scene: hash,
        });
    }
    frame_lightmaps(scene, &lm)
}

/// [`FrameLightmaps`] from a loaded bake of `scene` (not checked against its hash).
pub fn frame_lightmaps(scene: &Scene, lm: &Lightmaps) -> Result<SceneLightmaps, LightmapError> {
    let m = &lm.manifest;
    let mut entry_of_instance = vec![None; scene.instances.len()];
    let mut entries = Vec::with_capacity(m.instances.len());
    for e in &m.instances {
        let bad = |reason: String| LightmapError::BadEntry {
            instance: e.instance,
            name: e.name.clone(),
            reason,
        };
        let inst = scene
            .instances
            .get(e.instance)
            .ok_or_else(|| bad(format!("the scene has {} instances", scene.instances.len())))?;
        let mesh = scene
            .assets
            .meshes
            .get(inst.mesh.0 as usize)
            .ok_or_else(|| bad(format!("mesh {} does not exist", inst.mesh.0)))?;
        if e.atlas as usize >= lm.atlases.len() {
            return Err(bad(format!(
                "atlas {} of {} does not exist",
                e.atlas,
                lm.atlases.len()
            )));
        }
        let n = mesh.indices.len();
        let uvs: Vec<Vec2> = match e.uv_source {
            UvSource::Generated => {
                if e.uv1.len() != n {
                    return Err(bad(format!(
                        "{} generated UVs for {n} triangle corners",
                        e.uv1.len()
                    )));
                }
                e.uv1.iter().map(|&u| Vec2::from(u)).collect()
            }
            UvSource::Texcoord1 => {
                let uv1 = mesh
                    .uv1
                    .as_ref()
                    .ok_or_else(|| bad("the mesh has no TEXCOORD_1".into()))?;
                mesh.indices
                    .iter()
                    .map(|&k| uv1.get(k as usize).copied().map(Vec2::from))
                    .collect::<Option<Vec<_>>>()
                    .ok_or_else(|| bad("an index lies past TEXCOORD_1".into()))?
            }
        };
        let so = e.scale_offset;
        let corner_uvs = uvs
            .into_iter()
            .map(|u| (u * Vec2::new(so[0], so[1]) + Vec2::new(so[2], so[3])).to_array())
            .collect();
        entry_of_instance[e.instance] = Some(entries.len() as u32);
        entries.push(LightmapEntry {
            atlas: e.atlas,
            corner_uvs,
        });
    }
    let atlases = lm
        .atlases
        .iter()
        .map(|a| LightmapAtlas {
            width: a.width,
            height: a.height,
            texels: a.pixels.iter().map(|p| [p[0], p[1], p[2], 1.0]).collect(),
        })
        .collect();
    Ok(SceneLightmaps {
        lightmaps: Arc::new(FrameLightmaps {
            atlases,
            entries,
            filter: LightmapFilter::Bilinear,
            generation: next_generation(),
            probes: lm.probes.clone(),
        }),
        entry_of_instance,
        baked_lights: m
            .baked_lights
            .iter()
            .copied()
            .filter(|&l| l < scene.lights.len())
            .collect(),
    })
}
