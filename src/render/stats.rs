//! What a frame did: which passes ran, which were skipped and why, and timings.

use serde::Serialize;

/// One pass of the frame.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct PassStats {
    pub name: &'static str,
    pub ran: bool,
    /// Why the pass did not run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// GPU time from timestamp queries; `None` without timestamp support or when skipped.
    pub ms: Option<f64>,
}

/// What became of one shadow map this frame.
#[derive(Clone, Copy, Debug, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum ShadowMapState {
    /// Drawn this frame.
    Rendered,
    /// Last frame's map still holds: neither the light nor a caster in its frustum changed.
    Reused,
    /// Only dynamic casters in its frustum moved: its static casters' depth was copied
    /// from the static-depth atlas and only the dynamic casters drawn over it.
    Restored,
    /// No map: see the reason.
    Skipped,
}

/// One shadow map of a shadow-casting light (a spot light, a point-light face or a
/// directional cascade).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ShadowMapStats {
    /// Index of the light in the frame's lights.
    pub light: u32,
    /// `spot`, `point +x` .. `point -z`, `cascade 0` ..; `light` when the whole light
    /// was skipped.
    pub map: String,
    pub resolution: u32,
    pub state: ShadowMapState,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Its atlas block (page, x, y, side in texels), when it has one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub block: Option<[u32; 4]>,
}

/// The shadow atlas in one frame: its pages, how full, and the maps' resolutions.
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct ShadowAtlasStats {
    /// Side of a page in texels; pages opened (texture layers) and the most there may be.
    pub page_size: u32,
    pub pages: u32,
    pub max_pages: u32,
    /// Texels in allocated blocks, and in all the pages there may be.
    pub texels_used: u64,
    pub texels_capacity: u64,
    /// Lights that asked for shadows, and those that got maps.
    pub lights_asked: u32,
    pub lights_shadowed: u32,
    /// Steps every light's block was made smaller by so that all fit (0: none).
    pub downscaled_levels: u32,
    /// Maps per resolution (texels per side).
    pub resolutions: std::collections::BTreeMap<u32, u32>,
    /// Maps drawn whole, reused and restored this frame (see `FrameStats::shadow_maps`):
    /// `restored` maps copied their static casters' depth from the static-depth atlas
    /// and drew only their dynamic casters.
    pub rendered: u32,
    pub reused: u32,
    pub restored: u32,
    /// Maps whose static casters' depth was drawn into the static-depth atlas this frame
    /// (some of the `rendered` ones: they hold static and dynamic casters).
    pub static_drawn: u32,
    /// Caster triangles the maps drew this frame, and what full detail would have been:
    /// with levels of detail on, each map draws a caster run at the coarsest level
    /// whose error stays within one of the map's texels at its nearest caster.
    pub triangles: u64,
    pub triangles_full: u64,
}

/// An instance's lightmap entry the renderer could not use: the instance is drawn and
/// lit as if it had none.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct IgnoredLightmap {
    /// Index of the instance in the frame's instances.
    pub instance: u32,
    /// The lightmap entry it names.
    pub entry: u32,
    pub reason: String,
}

/// The exposure a frame used.
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct ExposureStats {
    /// `manual`, `ev100` or `auto`.
    pub mode: &'static str,
    /// The EV100 the frame was exposed at (see `frame::Exposure`); `None` for an auto
    /// frame whose result was not read back (frames in flight, before the first read).
    pub ev100: Option<f32>,
    /// `1 / (1.2 · 2^ev100)`: what multiplied the radiance before the tonemap.
    pub multiplier: Option<f32>,
}

/// The ambient occlusion a frame computed.
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct AoStats {
    /// `off` (also when the `ssao` pass skipped: see its reason) or `ssao`.
    pub mode: &'static str,
    /// The preset, and its slices × steps per side.
    pub preset: &'static str,
    pub slices: u32,
    pub steps: u32,
    /// `half`: the horizon search and denoise run at half the frame's width and height.
    pub resolution: &'static str,
    pub radius: f32,
    /// Earlier frames blended into this one's AO: the camera and the geometry held
    /// still that long (0: no history; the history's weight stops growing at 15).
    pub accumulated_frames: u32,
}

/// Counters and timings of one rendered frame.
#[derive(Clone, Debug, Default, Serialize)]
pub struct FrameStats {
    pub width: u32,
    pub height: u32,
    pub gbuffer_bytes_per_pixel: u32,
    pub passes: Vec<PassStats>,
    /// The exposure used, and the tonemap's name (`frame::Tonemap::name`).
    pub exposure: ExposureStats,
    pub tonemap: &'static str,
    pub ambient_occlusion: AoStats,
    pub draws: u32,
    pub instances_drawn: u32,
    /// Triangles of the visible instances at full detail (what the shadow and forward
    /// passes draw); the G-buffer's own count is in `geometry`.
    pub triangles: u64,
    /// Levels of detail and occlusion culling of the G-buffer's instances.
    pub geometry: super::geometry::GeometryStats,
    pub lights: u32,
    /// The lighting method that ran, and why it was chosen.
    pub method: &'static str,
    pub method_reason: String,
    /// The lighting shader's specialisations for this frame, each with why: code the
    /// frame does not need compiled out, or a faster source for the light data.
    pub shader_specialisations: Vec<String>,
    /// Light evaluations this frame (pixel × light pairs tested), when counting was on.
    pub light_evaluations: Option<u64>,
    /// Those of them inside the light's range (the useful work).
    pub useful_light_evaluations: Option<u64>,
    /// The tiled or clustered light lists: their pool and what the frame needed.
    pub light_lists: Option<LightListStats>,
    /// Bytes written to GPU buffers this frame (zero for a static scene after its first frame).
    pub upload_bytes: u64,
    /// CPU time from the start of encoding to GPU completion.
    pub wall_ms: f64,
    /// Every shadow map of every shadow-casting light: rendered, reused or skipped.
    pub shadow_maps: Vec<ShadowMapStats>,
    /// The shadow atlas's pages, fill and resolutions.
    pub shadow_atlas: ShadowAtlasStats,
    /// Instances lit by their lightmap entry.
    pub lightmapped_instances: u32,
    /// Instances whose lightmap entry was unusable, with the reason.
    pub lightmaps_ignored: Vec<IgnoredLightmap>,
    /// How many frames before this one the pass timings were measured: 0 when the
    /// frame waited for the GPU, 1 to `timing::RING` with frames in flight, `None` before any
    /// timings came back.
    pub timings_frames_late: Option<u64>,
    /// GPU memory of this view's targets (G-buffer, HDR, stencil, baked).
    pub target_bytes: u64,
    /// GPU memory of textures the pool holds for reuse by later frames and views.
    pub pool_bytes: u64,
    /// GPU memory of the material textures (mip chains included).
    pub texture_bytes: u64,
    /// Time spent building mip chains and uploading material textures (when they first
    /// arrive; zero after).
    pub texture_upload_ms: f64,
    /// What the renderer draws differently from what the materials ask: alpha-blended
    /// materials drawn as masks, textures reduced or replaced at upload.
    pub material_warnings: Vec<String>,
    /// What the transparency pass drew (all zero when it did not run).
    pub transparency: TransparencyStats,
    /// Instances, lights and view settings the renderer ignored or clamped because
    /// their numbers cannot be drawn (NaN or infinite transforms, zero or NaN ranges…).
    pub ignored_entities: Vec<super::sanitize::IgnoredEntity>,
    /// HDR pixels holding a NaN or an infinity, counted on the GPU when
    /// `ViewSettings::count_nonfinite` asked (and the frame is lit).
    pub nonfinite_pixels: Option<u64>,
    /// The environment map: its size and prefilter time, or why the frame has none.
    pub environment: super::passes::environment::EnvironmentStats,
    /// The reflection probes: each one's capture (or why not), or why the frame has none.
    pub probes: super::passes::probes::ProbeFrameStats,
}

/// The light lists of tiled and clustered lighting, sized by demand each frame from one
/// pool of 16-bit entries (`passes::clustered`).
#[derive(Clone, Debug, Default, Serialize)]
pub struct LightListStats {
    /// `tiles` or `clusters`.
    pub grid: &'static str,
    pub lists: u32,
    /// Entries the pool holds this frame.
    pub pool_entries: u64,
    /// How many frames ago the numbers below were measured (0: this frame; `None`:
    /// none came back yet).
    pub measured_frames_ago: Option<u64>,
    /// Entries the lists needed (each list rounded up to even).
    pub entries_needed: Option<u64>,
    /// Lists that overflowed (the pool was too small, or a light index past 65,535):
    /// their pixels looped over every light.
    pub overflowing: Option<u32>,
    /// The longest list's entries.
    pub longest: Option<u32>,
}

/// The transparency pass's work in one frame.
#[derive(Clone, Debug, Default, Serialize)]
pub struct TransparencyStats {
    /// `sorted` or `oit` (`frame::Transparency::name`).
    pub mode: &'static str,
    /// Blended instances drawn, instanced draws issued for them, and pipeline changes
    /// between those draws (sorted instances share one pipeline per face culling).
    pub instances: u32,
    pub draws: u32,
    pub pipeline_switches: u32,
    /// The light-list variant the frame's transparent draws share (its capacity, or
    /// `any`), and the longest list among them.
    pub list_variant: &'static str,
    pub longest_list: u32,
    /// Light evaluations of transparent fragments (fragment × light pairs tested, and
    /// those inside the light's range), when counting was on.
    pub light_evaluations: Option<u64>,
    pub useful_light_evaluations: Option<u64>,
}

impl FrameStats {
    pub fn pass(&self, name: &str) -> Option<&PassStats> {
        self.passes.iter().find(|p| p.name == name)
    }

    /// Shadow maps in `state`.
    pub fn shadow_maps_in(&self, state: ShadowMapState) -> usize {
        self.shadow_maps.iter().filter(|m| m.state == state).count()
    }
}
