//! Lightmap baker: static lights' direct light and diffuse interreflections, traced on
//! [`crate::trace`] into linear HDR irradiance atlases plus a JSON manifest.
//!
//! **What is static.** An instance is baked when its glTF node's extras hold
//! `"lamplight_static": true` ([`crate::scene::Scene::static_instances`]), or every
//! instance with [`Selection::All`] (`--static all`). Only static instances occlude and
//! bounce light in the bake; their emissive materials are light sources.
//! **Which lights are baked.** A light whose extras (on the light or its node) hold
//! `"lamplight_baked": true` ([`crate::scene::Scene::baked_lights`]), or every light
//! with [`Selection::All`] (`--bake-lights all`). The manifest lists them so the run
//! time does not add them again on lightmapped objects; the others stay dynamic.
//!
//! The atlases store irradiance `E` (W/m² per unit radiance scale, RGB); a diffuse
//! surface of albedo ρ shows `ρ E / π`. Texel `k` of the bake (atlas by atlas, row by
//! row over covered texels) draws its random numbers from `(seed, k)` alone, so a bake
//! is the same whatever the thread count and however it is split into tiles.
//!
//! Steps: [`uv`] (lightmap UVs, packing), [`raster`] (texels), [`transport`] (light),
//! [`post`] (fill, denoise, dilate, stitch), [`manifest`] (the index); writing is
//! atomic and content-hashed ([`bake_to_dir`]), shares merge ([`merge_dir`]).
//! [`build_step`] runs a bake from a game's `build.rs`. [`probes`] bakes the scene's
//! reflection probes' cubes beside the atlases.

mod build_step;
pub mod lookup;
pub mod manifest;
mod merge;
mod post;
pub mod probes;
mod raster;
pub mod runtime;
pub mod shares;
mod status;
mod transport;
mod uv;

use crate::frame::LightData;
use crate::hdr::HdrImage;
use crate::reference::material::MaterialTable;
use crate::scene::{Material, Scene};
use crate::trace::TraceScene;
use glam::{Vec2, Vec3};
use manifest::{
    AtlasEntry, BAKER_VERSION, BakeFigures, InstanceEntry, MANIFEST_FILE, Manifest,
    ProbeSettingsEntry, SettingsEntry, UvSource,
};
use rayon::prelude::*;
use sha2::{Digest, Sha256};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::time::Instant;
use transport::{Emitter, Transport};
use uv::{InstanceGeometry, Layout};

pub use build_step::{BuildStepError, BuildStepReport, bake_if_changed, build_step, scene_inputs};
pub use lookup::{Lightmaps, bicubic, bilinear, render_lightmapped, render_lightmapped_with};
pub use merge::{MergeError, MergeOptions, merge_dir, merge_dir_with};
pub use probes::{ProbeBakeSettings, ProbeFileError};
pub use runtime::{LightmapError, SceneLightmaps, frame_lightmaps, load_frame_lightmaps};
pub use shares::{SchedulerShare, TileEnvError, tile_from_env, tile_from_vars};
pub use status::{BakeStatus, SetStatus, ShareState, StaleSet, bake_status};
pub use uv::MAX_TEXELS;

/// Which instances or lights take part.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Selection {
    /// Those the glTF extras mark (see the module docs).
    #[default]
    Extras,
    All,
    /// [`Selection::Extras`] when any node or light of the scene carries lamplight's
    /// bake extras (`lamplight_static` or `lamplight_baked`), [`Selection::All`] when
    /// none does (a scene from another tool). Resolved before anything is recorded:
    /// manifests and shares hold `extras` or `all`.
    Auto,
}

impl Selection {
    pub fn name(self) -> &'static str {
        match self {
            Selection::Extras => "extras",
            Selection::All => "all",
            Selection::Auto => "auto",
        }
    }

    pub fn parse(s: &str) -> Result<Selection, String> {
        match s {
            "extras" => Ok(Selection::Extras),
            "all" => Ok(Selection::All),
            "auto" => Ok(Selection::Auto),
            _ => Err(format!("`{s}` is not `auto`, `extras` or `all`")),
        }
    }
}

/// Whether any instance or light of `scene` carries lamplight's bake extras.
pub fn has_bake_extras(scene: &Scene) -> bool {
    !scene.static_instances.is_empty() || !scene.baked_lights.is_empty()
}

/// Default [`texel_budget`](texels_per_unit_for_budget): one 1024 × 1024 atlas.
pub const DEFAULT_TEXEL_BUDGET: u64 = 1 << 20;

/// Names of a list of things, at most `max` of them, then "and N more".
fn name_list(names: impl ExactSizeIterator<Item = String>, max: usize) -> String {
    let n = names.len();
    let mut v: Vec<String> = names.take(max).collect();
    if n > max {
        v.push(format!("and {} more", n - max));
    }
    v.join(", ")
}

/// How a bake is sampled and laid out.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BakeSettings {
    /// Lightmap texels per world unit along each axis.
    pub texels_per_unit: f32,
    /// Samples per texel.
    pub samples: u32,
    /// Diffuse bounces after the direct light (0 = direct only).
    pub bounces: u32,
    pub seed: u64,
    /// Texels of padding around every chart.
    pub padding: u32,
    /// Largest atlas side.
    pub max_atlas_size: u32,
    /// Edge-aware denoiser after the light (off by default; reported in the figures).
    pub denoise: bool,
    pub statics: Selection,
    pub lights: Selection,
}

impl Default for BakeSettings {
    fn default() -> Self {
        BakeSettings {
            texels_per_unit: 8.0,
            samples: 64,
            bounces: 2,
            seed: 0,
            padding: 2,
            max_atlas_size: 4096,
            denoise: false,
            statics: Selection::Extras,
            lights: Selection::Extras,
        }
    }
}

impl BakeSettings {
    /// Resolves [`Selection::Auto`] for `scene`, with a note for the user saying which
    /// instances and lights were taken as static and baked when the scene carries no
    /// lamplight extras (empty when nothing was decided for them).
    pub fn resolve(&self, scene: &Scene) -> (BakeSettings, Vec<String>) {
        let mut s = *self;
        let mut notes = Vec::new();
        if s.statics != Selection::Auto && s.lights != Selection::Auto {
            return (s, notes);
        }
        let by_extras = has_bake_extras(scene);
        let pick = if by_extras {
            Selection::Extras
        } else {
            Selection::All
        };
        if s.statics == Selection::Auto {
            s.statics = pick;
            if !by_extras {
                notes.push(format!(
                    "no node carries lamplight's extras: baking all {} instance(s) as static ({}); mark nodes with {{\"lamplight_static\": true}} or pass --static to choose",
                    scene.instances.len(),
                    name_list(scene.instances.iter().map(|i| i.name.clone()), 12)
                ));
            }
        }
        if s.lights == Selection::Auto {
            s.lights = pick;
            if !by_extras {
                notes.push(if scene.lights.is_empty() {
                    "no node carries lamplight's extras and the scene has no lights: only emissive surfaces light the bake".to_string()
                } else {
                    format!(
                        "no light carries lamplight's extras: baking all {} light(s) ({}); the manifest lists them so the run time does not add them again; mark lights with {{\"lamplight_baked\": true}} or pass --bake-lights to choose",
                        scene.lights.len(),
                        name_list(scene.lights.iter().map(|l| l.name.clone()), 12)
                    )
                });
            }
        }
        (s, notes)
    }

    fn entry(&self) -> SettingsEntry {
        SettingsEntry {
            texels_per_unit: self.texels_per_unit,
            samples: self.samples,
            bounces: self.bounces,
            seed: self.seed,
            padding: self.padding,
            max_atlas_size: self.max_atlas_size,
            denoise: self.denoise,
            statics: self.statics.name().into(),
            lights: self.lights.name().into(),
        }
    }

    fn from_entry(e: &SettingsEntry) -> Result<BakeSettings, BakeError> {
        let sel = |s: &str| Selection::parse(s).map_err(BakeError::Share);
        Ok(BakeSettings {
            texels_per_unit: e.texels_per_unit,
            samples: e.samples,
            bounces: e.bounces,
            seed: e.seed,
            padding: e.padding,
            max_atlas_size: e.max_atlas_size,
            denoise: e.denoise,
            statics: sel(&e.statics)?,
            lights: sel(&e.lights)?,
        })
    }
}

/// Largest accepted [`BakeSettings::max_atlas_size`].
pub const MAX_ATLAS_SIZE: u32 = 16384;
/// Largest accepted [`BakeSettings::padding`].
pub const MAX_PADDING: u32 = 64;

/// Why a bake could not run.
#[derive(Debug, thiserror::Error)]
pub enum BakeError {
    #[error("texels per unit {0} must be a positive, finite number")]
    TexelDensity(f32),
    #[error("samples per texel must be at least 1")]
    ZeroSamples,
    #[error("atlas size {0} is outside 16..={MAX_ATLAS_SIZE}")]
    AtlasSize(u32),
    #[error("padding {0} is above the limit of {MAX_PADDING} texels")]
    Padding(u32),
    #[error(
        "{texels} lightmap texels at {texels_per_unit} texels per unit exceed the limit of {limit}; lower --texels-per-unit"
    )]
    TooManyTexels {
        texels: u64,
        limit: u64,
        texels_per_unit: f32,
    },
    #[error(
        "instance {instance} ({name}) needs a {width}x{height} lightmap at {texels_per_unit} texels per unit, above the atlas limit of {limit}; lower --texels-per-unit"
    )]
    ChartTooLarge {
        instance: usize,
        name: String,
        width: u64,
        height: u64,
        limit: u32,
        texels_per_unit: f32,
    },
    #[error(
        "no instance is static ({instances} in the scene): mark nodes with extras {{\"lamplight_static\": true}} or bake with --static all"
    )]
    NoStaticInstances { instances: usize },
    #[error("instance {instance} refers to mesh {mesh}, which does not exist")]
    MissingMesh { instance: usize, mesh: u32 },
    #[error("{path}: {reason}")]
    Io { path: PathBuf, reason: String },
    #[error("bake shares: {0}")]
    Share(String),
    #[error("texel budget {0} is outside 1..={MAX_TEXELS}")]
    TexelBudget(u64),
    #[error(
        "the static instances have no surface area ({instances} instance(s)): no texel density fits them; pass --texels-per-unit"
    )]
    NoSurface { instances: usize },
    #[error(transparent)]
    Scheduler(#[from] TileEnvError),
    #[error(transparent)]
    Merge(#[from] merge::MergeError),
    /// A baked reflection probe's cube is missing, damaged or of the wrong size.
    #[error(transparent)]
    Probe(#[from] ProbeFileError),
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> BakeError {
    BakeError::Io {
        path: path.to_path_buf(),
        reason: e.to_string(),
    }
}

/// One share of a bake: `index` of `count` (0-based), `--tile index/count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Tile {
    pub index: u32,
    pub count: u32,
}

impl Tile {
    /// `I/N` with `0 <= I < N`.
    pub fn parse(s: &str) -> Result<Tile, String> {
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| format!("`{s}` is not I/N, e.g. 0/4"))?;
        let parse = |v: &str| {
            v.trim()
                .parse::<u32>()
                .map_err(|_| format!("`{v}` in `{s}` is not a whole number"))
        };
        let (index, count) = (parse(i)?, parse(n)?);
        if count == 0 || index >= count {
            return Err(format!("tile {index}/{count}: need 0 <= I < N"));
        }
        Ok(Tile { index, count })
    }
}

/// Raw per-texel results of a range of the bake's texels.
#[derive(Clone, Debug, PartialEq)]
pub struct RawTexels {
    pub start: usize,
    /// RGB irradiance and validity (1 valid, 0 inside geometry) per texel.
    pub values: Vec<[f32; 4]>,
    pub rays: u64,
    pub seconds: f64,
}

/// A finished bake in memory.
#[derive(Clone, Debug)]
pub struct BakeOutput {
    pub atlases: Vec<HdrImage>,
    /// Per atlas, whether each texel is covered by a triangle.
    pub covered: Vec<Vec<bool>>,
    /// The manifest (atlas file names and hashes are filled in when written).
    pub manifest: Manifest,
    /// Mean bilinear difference across seams before and after stitching.
    pub seam_error: (f64, f64),
    /// The baked reflection probes (file hashes filled in when written).
    pub probes: Vec<probes::BakedProbe>,
}

/// A planned bake: layout, texels and the scene to trace, ready to run in shares.
pub struct BakeJob<'a> {
    scene: &'a Scene,
    settings: BakeSettings,
    statics: Vec<usize>,
    baked_lights: Vec<usize>,
    layout: Layout,
    texels: Vec<raster::Texel>,
    trace: TraceScene,
    lights: Vec<LightData>,
    emitters: Vec<Emitter>,
    input_hash: String,
    warnings: Vec<String>,
    probes: ProbeBakeSettings,
}

impl<'a> BakeJob<'a> {
    /// The same job baking the scene's reflection probes with `probes` (the default:
    /// [`ProbeBakeSettings::default`]); the input hash follows.
    pub fn with_probes(mut self, probes: ProbeBakeSettings) -> BakeJob<'a> {
        self.input_hash = input_hash(
            self.scene,
            &self.settings,
            &self.statics,
            &self.baked_lights,
            probe_entry(self.scene, &probes).as_ref(),
        );
        self.probes = probes;
        self
    }

    /// Validates the settings, selects static instances and baked lights, lays out the
    /// lightmaps, rasterises the texels and builds the BVH of the static geometry.
    pub fn new(scene: &'a Scene, settings: &BakeSettings) -> Result<BakeJob<'a>, BakeError> {
        let s = &settings.resolve(scene).0;
        let (statics, baked_lights) = select(scene, s)?;
        let mut warnings = Vec::new();
        let geometry: Vec<InstanceGeometry> = statics
            .iter()
            .map(|&i| {
                let inst = &scene.instances[i];
                let mesh = &scene.assets.meshes[inst.mesh.0 as usize];
                if mesh.uv1.as_ref().is_some_and(|u| u.len() != mesh.positions.len()) {
                    warnings.push(format!(
                        "instance {i} ({}): TEXCOORD_1 count differs from POSITION; generating lightmap UVs",
                        inst.name
                    ));
                }
                InstanceGeometry::new(i, &inst.name, mesh, &inst.world)
            })
            .collect();
        let layout = uv::layout(&geometry, s.texels_per_unit, s.padding, s.max_atlas_size)?;
        warnings.extend(layout.warnings.iter().cloned());
        let texels = raster::rasterize(&geometry, &layout);
        let frame_instances: Vec<crate::frame::InstanceData> = statics
            .iter()
            .map(|&i| {
                let inst = &scene.instances[i];
                crate::frame::InstanceData::new(&scene.assets, inst.mesh, inst.material, inst.world)
            })
            .collect();
        let trace = TraceScene::from_instances(&scene.assets, &frame_instances);
        let lights: Vec<LightData> = baked_lights
            .iter()
            .map(|&i| LightData::new(&scene.lights[i].kind, &scene.lights[i].world))
            .collect();
        let emitters = emitters(scene, &geometry);
        if lights.is_empty() && emitters.is_empty() {
            warnings.push(
                "no baked light sources (no baked lights, no emissive static surfaces): the lightmaps are black"
                    .into(),
            );
        }
        let probes = ProbeBakeSettings::default();
        let input_hash = input_hash(
            scene,
            s,
            &statics,
            &baked_lights,
            probe_entry(scene, &probes).as_ref(),
        );
        Ok(BakeJob {
            scene,
            settings: *s,
            statics,
            baked_lights,
            layout,
            texels,
            trace,
            lights,
            emitters,
            input_hash,
            warnings,
            probes,
        })
    }

    /// Covered texels over all atlases.
    pub fn texel_count(&self) -> usize {
        self.texels.len()
    }

    pub fn triangle_count(&self) -> usize {
        self.trace.triangle_count()
    }

    pub fn input_hash(&self) -> &str {
        &self.input_hash
    }

    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    pub fn settings(&self) -> &BakeSettings {
        &self.settings
    }

    /// Atlas sizes.
    pub fn atlas_sizes(&self) -> &[(u32, u32)] {
        &self.layout.atlases
    }

    /// Per atlas, whether each texel is covered by a triangle (as [`BakeOutput::covered`]).
    pub fn covered(&self) -> Vec<Vec<bool>> {
        let mut out: Vec<Vec<bool>> = self
            .layout
            .atlases
            .iter()
            .map(|&(w, h)| vec![false; w as usize * h as usize])
            .collect();
        for t in &self.texels {
            let w = self.layout.atlases[t.atlas as usize].0;
            out[t.atlas as usize][(t.y * w + t.x) as usize] = true;
        }
        out
    }

    /// The texels share `tile` covers: a contiguous, disjoint slice of the texel order.
    pub fn tile_range(&self, tile: Tile) -> Range<usize> {
        let n = self.texels.len() as u64;
        let at = |i: u32| (n * i as u64 / tile.count as u64) as usize;
        at(tile.index)..at(tile.index + 1)
    }

    /// Traces the texels of `range` on the rayon pool, with a progress bar when asked.
    pub fn run(&self, range: Range<usize>, progress: bool) -> RawTexels {
        let start = Instant::now();
        let t = Transport::new(
            &self.trace,
            MaterialTable::new(&self.scene.assets),
            self.lights.clone(),
            self.emitters.clone(),
            self.settings.samples,
            self.settings.bounces,
            self.settings.seed,
        );
        let bar = progress_bar(progress, range.len() as u64);
        let first = range.start;
        let results: Vec<(Vec<[f32; 4]>, u64)> = self.texels[range.clone()]
            .par_chunks(64)
            .enumerate()
            .map(|(c, chunk)| {
                let mut rays = 0;
                let out = chunk
                    .iter()
                    .enumerate()
                    .map(|(k, tx)| {
                        let r = t.texel(tx, (first + c * 64 + k) as u64);
                        rays += r.rays;
                        let [x, y, z] = r.irradiance;
                        [x, y, z, if r.valid { 1.0 } else { 0.0 }]
                    })
                    .collect();
                bar.inc(chunk.len() as u64);
                (out, rays)
            })
            .collect();
        bar.finish_and_clear();
        let rays = results.iter().map(|r| r.1).sum();
        RawTexels {
            start: first,
            values: results.into_iter().flat_map(|r| r.0).collect(),
            rays,
            seconds: start.elapsed().as_secs_f64(),
        }
    }

    /// Post-processes a whole bake's raw texels into atlases and the manifest.
    pub fn finish(&self, raw: &RawTexels) -> Result<BakeOutput, BakeError> {
        if raw.start != 0 || raw.values.len() != self.texels.len() {
            return Err(BakeError::Share(format!(
                "results cover texels {}..{}, the bake has {}",
                raw.start,
                raw.start + raw.values.len(),
                self.texels.len()
            )));
        }
        let s = &self.settings;
        let mut images: Vec<post::AtlasImage> = self
            .layout
            .atlases
            .iter()
            .map(|&(w, h)| {
                let n = w as usize * h as usize;
                post::AtlasImage {
                    width: w,
                    height: h,
                    texels: vec![Vec3::ZERO; n],
                    owner: vec![u32::MAX; n],
                    valid: vec![false; n],
                    normal: vec![Vec3::ZERO; n],
                }
            })
            .collect();
        let mut invalid = 0u64;
        for (t, v) in self.texels.iter().zip(&raw.values) {
            let img = &mut images[t.atlas as usize];
            let i = (t.y * img.width + t.x) as usize;
            img.texels[i] = Vec3::new(v[0], v[1], v[2]);
            img.owner[i] = t.instance;
            img.valid[i] = v[3] > 0.5;
            img.normal[i] = t.normal;
            invalid += (v[3] <= 0.5) as u64;
        }
        let (mut before, mut after, mut n_seams) = (0.0, 0.0, 0usize);
        for (a, img) in images.iter_mut().enumerate() {
            img.fill_invalid();
            if s.denoise {
                img.denoise();
            }
            img.dilate(s.padding + 2);
            let seams: Vec<uv::Seam> = self
                .layout
                .seams
                .iter()
                .filter(|x| x.atlas as usize == a)
                .copied()
                .collect();
            before += img.seam_error(&seams) * seams.len() as f64;
            img.stitch_seams(&seams, 8);
            after += img.seam_error(&seams) * seams.len() as f64;
            n_seams += seams.len();
        }
        let norm = n_seams.max(1) as f64;
        let covered = images
            .iter()
            .map(|i| i.owner.iter().map(|&o| o != u32::MAX).collect())
            .collect();
        let atlases = images
            .iter()
            .map(|i| HdrImage {
                width: i.width,
                height: i.height,
                pixels: i.texels.iter().map(|v| v.to_array()).collect(),
            })
            .collect();
        let samples = self.texels.len() as f64 * s.samples as f64;
        let probes = probes::bake_probes(
            self.scene,
            &self.trace,
            &self.statics,
            &self.probes,
            s.seed,
            &self.input_hash,
            false,
        );
        let mut manifest = self.manifest(BakeFigures {
            texels: self.texels.len() as u64,
            invalid_texels: invalid,
            triangles: self.trace.triangle_count() as u64,
            seconds: raw.seconds,
            texel_samples_per_second: samples / raw.seconds.max(1e-9),
        });
        manifest.probes = probes.iter().map(|p| p.entry.clone()).collect();
        manifest.probe_settings = probe_entry(self.scene, &self.probes);
        Ok(BakeOutput {
            atlases,
            covered,
            manifest,
            seam_error: (before / norm, after / norm),
            probes,
        })
    }

    fn manifest(&self, figures: BakeFigures) -> Manifest {
        let instances = self
            .statics
            .iter()
            .zip(&self.layout.instances)
            .map(|(&i, l)| {
                let (aw, ah) = self.layout.atlases[l.atlas as usize];
                let (aw, ah) = (aw as f32, ah as f32);
                let [x, y, w, h] = l.rect;
                let (scale_offset, uv1) = match l.uv_source {
                    UvSource::Generated => {
                        let o = Vec2::new(x as f32, y as f32);
                        let sz = Vec2::new(w as f32, h as f32);
                        let uv1 = l
                            .corners
                            .iter()
                            .flat_map(|c| match c {
                                Some(c) => c.map(|p| ((p - o) / sz).to_array()),
                                None => [[0.0; 2]; 3],
                            })
                            .collect();
                        (
                            [w as f32 / aw, h as f32 / ah, x as f32 / aw, y as f32 / ah],
                            uv1,
                        )
                    }
                    UvSource::Texcoord1 => (
                        [
                            l.uv_scale.x / aw,
                            l.uv_scale.y / ah,
                            l.uv_offset.x / aw,
                            l.uv_offset.y / ah,
                        ],
                        Vec::new(),
                    ),
                };
                InstanceEntry {
                    instance: i,
                    name: self.scene.instances[i].name.clone(),
                    atlas: l.atlas,
                    rect: l.rect,
                    scale_offset,
                    uv_source: l.uv_source,
                    uv1,
                }
            })
            .collect();
        Manifest {
            baker_version: BAKER_VERSION,
            input_hash: self.input_hash.clone(),
            settings: self.settings.entry(),
            baked_lights: self.baked_lights.clone(),
            atlases: self
                .layout
                .atlases
                .iter()
                .enumerate()
                .map(|(i, &(width, height))| AtlasEntry {
                    file: atlas_file(&self.input_hash, i),
                    width,
                    height,
                    sha256: String::new(),
                })
                .collect(),
            instances,
            figures,
            warnings: self.warnings.clone(),
            probes: Vec::new(),
            probe_settings: None,
        }
    }
}

/// Validates the settings and picks the static instances and baked lights.
fn select(scene: &Scene, s: &BakeSettings) -> Result<(Vec<usize>, Vec<usize>), BakeError> {
    let s = &s.resolve(scene).0;
    if !(s.texels_per_unit.is_finite() && s.texels_per_unit > 0.0) {
        return Err(BakeError::TexelDensity(s.texels_per_unit));
    }
    if s.samples == 0 {
        return Err(BakeError::ZeroSamples);
    }
    if !(16..=MAX_ATLAS_SIZE).contains(&s.max_atlas_size) {
        return Err(BakeError::AtlasSize(s.max_atlas_size));
    }
    if s.padding > MAX_PADDING {
        return Err(BakeError::Padding(s.padding));
    }
    let mut statics: Vec<usize> = match s.statics {
        Selection::All | Selection::Auto => (0..scene.instances.len()).collect(),
        Selection::Extras => scene
            .static_instances
            .iter()
            .copied()
            .filter(|&i| i < scene.instances.len())
            .collect(),
    };
    statics.sort_unstable();
    statics.dedup();
    if let Some(&i) = statics
        .iter()
        .find(|&&i| scene.instances[i].mesh.0 as usize >= scene.assets.meshes.len())
    {
        return Err(BakeError::MissingMesh {
            instance: i,
            mesh: scene.instances[i].mesh.0,
        });
    }
    if statics.is_empty() {
        return Err(BakeError::NoStaticInstances {
            instances: scene.instances.len(),
        });
    }
    let mut baked_lights: Vec<usize> = match s.lights {
        Selection::All | Selection::Auto => (0..scene.lights.len()).collect(),
        Selection::Extras => scene
            .baked_lights
            .iter()
            .copied()
            .filter(|&i| i < scene.lights.len())
            .collect(),
    };
    baked_lights.sort_unstable();
    baked_lights.dedup();
    Ok((statics, baked_lights))
}

/// The content hash [`BakeJob::input_hash`] would give, without laying anything out.
/// Probes baked with the default [`ProbeBakeSettings`] (when the scene has any).
pub fn input_hash_of(scene: &Scene, settings: &BakeSettings) -> Result<String, BakeError> {
    input_hash_with(
        scene,
        settings,
        probe_entry(scene, &ProbeBakeSettings::default()).as_ref(),
    )
}

/// [`input_hash_of`] for probes baked as `probes` records (`None`: none baked, as in
/// manifests written before probes were baked, whose hashes this reproduces).
pub fn input_hash_with(
    scene: &Scene,
    settings: &BakeSettings,
    probes: Option<&ProbeSettingsEntry>,
) -> Result<String, BakeError> {
    let settings = &settings.resolve(scene).0;
    let (statics, baked_lights) = select(scene, settings)?;
    Ok(input_hash(scene, settings, &statics, &baked_lights, probes))
}

/// What a bake of `scene` records of its probe settings: `None` without probes to bake.
pub fn probe_entry(scene: &Scene, probes: &ProbeBakeSettings) -> Option<ProbeSettingsEntry> {
    if scene.probes.is_empty() {
        None
    } else {
        probes.entry()
    }
}

/// The texel density that gives about `budget` lightmap texels over the surface of the
/// instances `settings` bakes: `sqrt(budget / area)`, rounded down to three significant
/// digits (so the printed figure, passed back as `--texels-per-unit`, is the same bake).
/// The covered texel count comes out a little above the budget for small charts
/// (conservative rasterisation adds their edges), padding comes on top in the atlas.
pub fn texels_per_unit_for_budget(
    scene: &Scene,
    settings: &BakeSettings,
    budget: u64,
) -> Result<f32, BakeError> {
    if budget == 0 || budget > MAX_TEXELS {
        return Err(BakeError::TexelBudget(budget));
    }
    // The density itself is not checked yet; any valid one selects the same instances.
    let probe = BakeSettings {
        texels_per_unit: 1.0,
        ..*settings
    };
    let (statics, _) = select(scene, &probe)?;
    let area = static_area(scene, &statics);
    if !(area.is_finite() && area > 0.0) {
        return Err(BakeError::NoSurface {
            instances: statics.len(),
        });
    }
    let d = (budget as f64 / area).sqrt();
    let digits = 10f64.powf(d.log10().floor() - 2.0);
    let rounded = (d / digits).floor() * digits;
    // Through the decimal text, so the value is exactly what `--texels-per-unit` parses.
    let text = format!(
        "{:.*}",
        (-(digits.log10().round()) as i32).max(0) as usize,
        rounded
    );
    let tpu: f32 = text.parse().unwrap_or(rounded as f32);
    if !(tpu.is_finite() && tpu > 0.0) {
        return Err(BakeError::TexelDensity(tpu));
    }
    Ok(tpu)
}

/// World-space surface area of the given instances.
pub fn static_area(scene: &Scene, statics: &[usize]) -> f64 {
    statics
        .iter()
        .map(|&i| {
            let inst = &scene.instances[i];
            let mesh = &scene.assets.meshes[inst.mesh.0 as usize];
            InstanceGeometry::new(i, &inst.name, mesh, &inst.world).area()
        })
        .sum()
}

/// Bakes the whole scene in memory.
pub fn bake(
    scene: &Scene,
    settings: &BakeSettings,
    progress: bool,
) -> Result<BakeOutput, BakeError> {
    let job = BakeJob::new(scene, settings)?;
    let raw = job.run(0..job.texel_count(), progress);
    job.finish(&raw)
}

fn atlas_file(hash: &str, i: usize) -> String {
    format!("lightmap-{}-{i}.exr", &hash[..12])
}

fn emitters(scene: &Scene, geometry: &[InstanceGeometry]) -> Vec<Emitter> {
    let mut out = Vec::new();
    let materials = &scene.assets.materials;
    for g in geometry {
        let inst = &scene.instances[g.instance];
        let id = (inst.material.0 as usize).min(materials.len().saturating_sub(1));
        let Some(m) = materials.get(id) else {
            continue;
        };
        let radiance = Vec3::from(m.emissive);
        if !(radiance.is_finite() && radiance.max_element() > 0.0) {
            continue;
        }
        let mesh = &scene.assets.meshes[inst.mesh.0 as usize];
        // A mirroring transform reverses the world-space winding; the front stays the
        // side the object-space winding faces.
        let side = if glam::Mat3::from_mat4(inst.world).determinant() < 0.0 {
            -1.0
        } else {
            1.0
        };
        for (k, v) in g.triangles.iter().enumerate() {
            let Some(v) = v else { continue };
            let corners = g.corners[k];
            let uv = |set: Option<&Vec<[f32; 2]>>| {
                corners.map(|i| {
                    Vec2::from(
                        set.and_then(|s| s.get(i as usize))
                            .copied()
                            .unwrap_or([0.0; 2]),
                    )
                })
            };
            let c = (v[1] - v[0]).cross(v[2] - v[0]);
            out.push(Emitter {
                v: *v,
                normal: c.normalize() * side,
                area: 0.5 * c.length(),
                radiance,
                material: id as u32,
                double_sided: m.double_sided,
                uv0: uv(Some(&mesh.uvs)),
                uv1: uv(mesh.uv1.as_ref()),
            });
        }
    }
    out
}

fn input_hash(
    scene: &Scene,
    s: &BakeSettings,
    statics: &[usize],
    baked_lights: &[usize],
    probes: Option<&ProbeSettingsEntry>,
) -> String {
    let mut h = Sha256::new();
    h.update(BAKER_VERSION.to_le_bytes());
    h.update(serde_json::to_vec(&s.entry()).unwrap_or_default());
    let f32s = |h: &mut Sha256, v: &[f32]| {
        for x in v {
            h.update(x.to_bits().to_le_bytes());
        }
    };
    for &i in statics {
        let inst = &scene.instances[i];
        h.update((i as u64).to_le_bytes());
        f32s(&mut h, &inst.world.to_cols_array());
        h.update(inst.material.0.to_le_bytes());
        let m = &scene.assets.meshes[inst.mesh.0 as usize];
        f32s(&mut h, m.positions.as_flattened());
        f32s(&mut h, m.normals.as_flattened());
        f32s(&mut h, m.uvs.as_flattened());
        if let Some(u) = &m.uv1 {
            h.update(b"uv1");
            f32s(&mut h, u.as_flattened());
        }
        if let Some(t) = &m.tangents {
            h.update(b"tangents");
            f32s(&mut h, t.as_flattened());
        }
        for x in &m.indices {
            h.update(x.to_le_bytes());
        }
    }
    for m in &scene.assets.materials {
        // Every field but the name can change what the bake sees.
        let unnamed = Material {
            name: String::new(),
            ..m.clone()
        };
        h.update(format!("{unnamed:?}").as_bytes());
        for (t, _) in m.textures() {
            if let Some(t) = scene.assets.textures.get(t.texture.0 as usize) {
                h.update(t.width.to_le_bytes());
                h.update(t.height.to_le_bytes());
                h.update(&t.rgba8);
            }
        }
    }
    for &i in baked_lights {
        let l = LightData::new(&scene.lights[i].kind, &scene.lights[i].world);
        h.update(format!("{l:?}").as_bytes());
    }
    // Only bakes with probes hash them (and every light, which their cubes show):
    // bakes without keep the hashes they always had.
    if let Some(p) = probes {
        h.update(b"probes");
        h.update(serde_json::to_vec(p).unwrap_or_default());
        probes::hash_probes(&mut h, &scene.probes);
        for l in &scene.lights {
            let l = LightData::new(&l.kind, &l.world);
            h.update(format!("{l:?}").as_bytes());
        }
    }
    h.finalize()
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect::<String>()
}

fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

fn progress_bar(progress: bool, len: u64) -> indicatif::ProgressBar {
    if !progress {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::with_draw_target(
        Some(len),
        indicatif::ProgressDrawTarget::stderr(),
    );
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "bake {bar:40} {pos}/{len} texels, {elapsed} elapsed, ETA {eta}",
        )
        .expect("valid template"),
    );
    bar
}

/// What [`bake_to_dir`] or [`merge_dir`] did.
#[derive(Clone, Debug, PartialEq)]
pub enum BakeReport {
    /// The directory already holds this bake; nothing was traced or written.
    UpToDate { manifest: PathBuf },
    /// A full bake was written.
    Written {
        manifest: PathBuf,
        atlases: Vec<PathBuf>,
        texels: u64,
        seconds: f64,
        seam_error: (f64, f64),
    },
    /// One share (`--tile`) was written, for [`merge_dir`].
    Share {
        path: PathBuf,
        tile: Tile,
        texels: u64,
        /// Wall time of the share, layout and BVH included.
        seconds: f64,
    },
}

/// Whether `dir` holds a complete, undamaged bake with this input hash.
pub fn is_up_to_date(dir: &Path, input_hash: &str) -> bool {
    let Ok(bytes) = std::fs::read(dir.join(MANIFEST_FILE)) else {
        return false;
    };
    let Ok(m) = serde_json::from_slice::<Manifest>(&bytes) else {
        return false;
    };
    m.baker_version == BAKER_VERSION
        && m.input_hash == input_hash
        && m.atlases
            .iter()
            .all(|a| std::fs::read(dir.join(&a.file)).is_ok_and(|b| sha256_hex(&b) == a.sha256))
        && m.probes
            .iter()
            .all(|p| std::fs::read(dir.join(&p.file)).is_ok_and(|b| sha256_hex(&b) == p.sha256))
}

/// Bakes into `dir` (or, with `tile`, writes that share under `dir/shares/`). Does
/// nothing when the directory already holds the same bake. Atlases are written first
/// under hash-named files, then the manifest replaces the old one in one rename, then
/// the previous bake's atlases are removed: an interrupted bake leaves the previous
/// result usable.
pub fn bake_to_dir(
    scene: &Scene,
    settings: &BakeSettings,
    dir: &Path,
    tile: Option<Tile>,
    progress: bool,
) -> Result<(BakeReport, Vec<String>), BakeError> {
    bake_to_dir_with(
        scene,
        settings,
        &ProbeBakeSettings::default(),
        dir,
        tile,
        progress,
    )
}

/// [`bake_to_dir`] baking the scene's reflection probes with `probes`. A share
/// (`tile`) takes only the default probe settings: the merge bakes the probes.
pub fn bake_to_dir_with(
    scene: &Scene,
    settings: &BakeSettings,
    probes: &ProbeBakeSettings,
    dir: &Path,
    tile: Option<Tile>,
    progress: bool,
) -> Result<(BakeReport, Vec<String>), BakeError> {
    if tile.is_some() && !scene.probes.is_empty() && *probes != ProbeBakeSettings::default() {
        return Err(BakeError::Share(
            "probe settings other than the defaults do not go with --tile: bake-merge bakes the probes, with the defaults".into(),
        ));
    }
    // Checked before any layout or BVH work: an up-to-date bake costs a hash.
    let hash = input_hash_with(scene, settings, probe_entry(scene, probes).as_ref())?;
    if is_up_to_date(dir, &hash) {
        return Ok((
            BakeReport::UpToDate {
                manifest: dir.join(MANIFEST_FILE),
            },
            Vec::new(),
        ));
    }
    if let Some(tile) = tile {
        let path = shares::share_path(dir, &hash, tile);
        if shares::read_share(&path).is_ok_and(|(h, _)| h.input_hash == hash) {
            return Ok((BakeReport::UpToDate { manifest: path }, Vec::new()));
        }
    }
    let started = shares::now_unix();
    let job = BakeJob::new(scene, settings)?.with_probes(probes.clone());
    let warnings = job.warnings.clone();
    match tile {
        Some(tile) => {
            let range = job.tile_range(tile);
            let mut header = shares::ShareHeader::new(&job, tile, range.clone(), started);
            let marker = shares::marker_path(dir, &hash, tile);
            shares::write_marker(&marker, &header)?;
            let raw = job.run(range, progress);
            header.rays = raw.rays;
            header.seconds = raw.seconds;
            let path = shares::share_path(dir, &hash, tile);
            shares::write_share(&path, &mut header, &raw.values)?;
            let _ = std::fs::remove_file(&marker);
            Ok((
                BakeReport::Share {
                    path,
                    tile,
                    texels: raw.values.len() as u64,
                    seconds: header.finished_unix - header.started_unix,
                },
                warnings,
            ))
        }
        None => {
            let raw = job.run(0..job.texel_count(), progress);
            let out = job.finish(&raw)?;
            Ok((write_output(dir, out)?, warnings))
        }
    }
}

/// Writes a finished bake into `dir` atomically (see [`bake_to_dir`]).
pub fn write_output(dir: &Path, mut out: BakeOutput) -> Result<BakeReport, BakeError> {
    std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
    let previous: Vec<String> = std::fs::read(dir.join(MANIFEST_FILE))
        .ok()
        .and_then(|b| serde_json::from_slice::<Manifest>(&b).ok())
        .map(|m| {
            m.atlases
                .into_iter()
                .map(|a| a.file)
                .chain(m.probes.into_iter().map(|p| p.file))
                .collect()
        })
        .unwrap_or_default();
    let mut paths = Vec::new();
    for (entry, img) in out.manifest.atlases.iter_mut().zip(&out.atlases) {
        let path = dir.join(&entry.file);
        img.save_exr(&path).map_err(|e| io_err(&path, e))?;
        let bytes = std::fs::read(&path).map_err(|e| io_err(&path, e))?;
        entry.sha256 = sha256_hex(&bytes);
        paths.push(path);
    }
    for (entry, p) in out.manifest.probes.iter_mut().zip(&out.probes) {
        let path = dir.join(&entry.file);
        let bytes = crate::ktx2::encode_rgba16f(&p.cube);
        crate::io::write_atomic(&path, &bytes).map_err(|e| io_err(&path, e))?;
        entry.sha256 = sha256_hex(&bytes);
    }
    let manifest_path = dir.join(MANIFEST_FILE);
    let json = serde_json::to_vec_pretty(&out.manifest).map_err(|e| io_err(&manifest_path, e))?;
    crate::io::write_atomic(&manifest_path, &json).map_err(|e| io_err(&manifest_path, e))?;
    for old in previous {
        let kept = out.manifest.atlases.iter().any(|a| a.file == old)
            || out.manifest.probes.iter().any(|p| p.file == old);
        if !kept {
            let _ = std::fs::remove_file(dir.join(old));
        }
    }
    Ok(BakeReport::Written {
        manifest: manifest_path,
        atlases: paths,
        texels: out.manifest.figures.texels,
        seconds: out.manifest.figures.seconds,
        seam_error: out.seam_error,
    })
}
