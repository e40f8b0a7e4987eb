//! The seam between the ECS and the renderer: plain data describing one frame.
//! The renderer consumes only these types.

use crate::lights::{LightListBuilder, ObjectLightLists};
use crate::math::{Aabb, Frustum, perspective_reverse_z};
use crate::scene::{Assets, LightKind, MaterialId, MeshId, Scene, SceneCamera};
use glam::{Mat4, Vec3};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// A generation number no other call has returned. Every `*_generation` of a
/// [`FrameData`] comes from here, so frames from different sources (ECS worlds,
/// [`FrameData::from_scene`]) never claim to be equal to a renderer that saw both.
pub fn next_generation() -> u64 {
    static NEXT: AtomicU64 = AtomicU64::new(1);
    NEXT.fetch_add(1, Ordering::Relaxed)
}

/// What the final image shows.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum DebugView {
    /// Lit, tonemapped image.
    #[default]
    Final,
    Albedo,
    Normal,
    Depth,
    MaterialId,
    /// Lights evaluated per pixel, as a heat map (black 0, blue few, red/white many).
    LightHeatmap,
    /// The screen-space ambient occlusion buffer, grey (white: unoccluded); white
    /// everywhere when the `ssao` pass does not run.
    Ao,
}

impl DebugView {
    pub const ALL: [DebugView; 7] = [
        DebugView::Final,
        DebugView::Albedo,
        DebugView::Normal,
        DebugView::Depth,
        DebugView::MaterialId,
        DebugView::LightHeatmap,
        DebugView::Ao,
    ];

    pub fn name(self) -> &'static str {
        match self {
            DebugView::Final => "final",
            DebugView::Albedo => "albedo",
            DebugView::Normal => "normal",
            DebugView::Depth => "depth",
            DebugView::MaterialId => "material-id",
            DebugView::LightHeatmap => "light-heatmap",
            DebugView::Ao => "ao",
        }
    }

    pub fn parse(s: &str) -> Option<DebugView> {
        DebugView::ALL.into_iter().find(|v| v.name() == s)
    }

    pub fn next(self) -> DebugView {
        let i = DebugView::ALL.iter().position(|v| *v == self).unwrap_or(0);
        DebugView::ALL[(i + 1) % DebugView::ALL.len()]
    }
}

/// How lights are applied: the lecture's strategies, all selectable at run time.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum LightingMethod {
    /// Every fragment of every object loops over every light.
    ForwardNaive,
    /// Per-object light lists from the CPU, shaders specialised for 4/8/16/32 lights.
    ForwardLists,
    /// Depth pre-pass, then one additive pass per light over the objects it lights.
    ForwardMultipass,
    /// G-buffer, then every pixel loops over every light.
    DeferredNaive,
    /// G-buffer, then each light's bounding volume is rasterised and shades what it covers.
    DeferredVolumes,
    /// G-buffer, 16×16 screen tiles with depth bounds culled in a compute pass.
    DeferredTiled,
    /// G-buffer, tiles × exponential depth slices.
    DeferredClustered,
    /// The cheapest method for the frame; the stats say which ran.
    #[default]
    Auto,
}

impl LightingMethod {
    pub const ALL: [LightingMethod; 8] = [
        LightingMethod::ForwardNaive,
        LightingMethod::ForwardLists,
        LightingMethod::ForwardMultipass,
        LightingMethod::DeferredNaive,
        LightingMethod::DeferredVolumes,
        LightingMethod::DeferredTiled,
        LightingMethod::DeferredClustered,
        LightingMethod::Auto,
    ];

    pub fn name(self) -> &'static str {
        match self {
            LightingMethod::ForwardNaive => "forward-naive",
            LightingMethod::ForwardLists => "forward-lists",
            LightingMethod::ForwardMultipass => "forward-multipass",
            LightingMethod::DeferredNaive => "deferred-naive",
            LightingMethod::DeferredVolumes => "deferred-volumes",
            LightingMethod::DeferredTiled => "deferred-tiled",
            LightingMethod::DeferredClustered => "deferred-clustered",
            LightingMethod::Auto => "auto",
        }
    }

    pub fn parse(s: &str) -> Option<LightingMethod> {
        LightingMethod::ALL.into_iter().find(|v| v.name() == s)
    }

    pub fn next(self) -> LightingMethod {
        let i = LightingMethod::ALL
            .iter()
            .position(|v| *v == self)
            .unwrap_or(0);
        LightingMethod::ALL[(i + 1) % LightingMethod::ALL.len()]
    }

    pub fn is_deferred(self) -> bool {
        !matches!(
            self,
            LightingMethod::ForwardNaive
                | LightingMethod::ForwardLists
                | LightingMethod::ForwardMultipass
        )
    }
}

pub use crate::shading::Tonemap;

/// How a view's exposure is chosen: the multiplier applied to scene radiance (in nits,
/// cd/m²) before the [`Tonemap`].
///
/// Photographic exposure uses the saturation-based formula for a sensor of ISO 100:
/// the largest radiance that does not saturate is `L_max = 1.2 · 2^EV100` (78/(S·q),
/// S = 100, q = 0.65), so the multiplier is `1 / (1.2 · 2^EV100)` ([`ev100_to_multiplier`]).
/// EV100 0 is a dim room (L_max 1.2 nits), 15 is a sunny day.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Exposure {
    /// A plain multiplier (1.0: radiance unchanged).
    Manual(f32),
    /// Photographic exposure value at ISO 100.
    Ev100(f32),
    /// Metered from the frame's own HDR image ([`AutoExposure`]).
    Auto(AutoExposure),
}

/// Auto exposure's metering and adaptation.
///
/// The frame's luminance `Y = 0.2126 R + 0.7152 G + 0.0722 B` is averaged
/// geometrically (the mean of `log2 Y`) over the pixels that see geometry and are not
/// black (`Y >` [`AutoExposure::MIN_LUMINANCE`]): the background of an open scene
/// (where the GPU's depth is clear; on the CPU, pixels of exactly
/// [`crate::shading::BACKGROUND`]) and unlit black do not count. The target
/// is the exposure that maps that average to `key` (middle grey, 0.18):
/// `EV100 = log2(Y_avg / (1.2 · key))`, clamped to `[min_ev100, max_ev100]`
/// ([`AutoExposure::target_ev100`]). A view's first frame takes the target as is, so a
/// single still is exposed for itself; later frames move towards it exponentially,
/// `ev += (target - ev) · (1 - exp(-dt · speed))`, with `speed_up` when the image got
/// brighter (EV rises) and `speed_down` when it got darker.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AutoExposure {
    /// What the average luminance maps to after exposure.
    pub key: f32,
    pub min_ev100: f32,
    pub max_ev100: f32,
    /// Adaptation rates, per second, towards a brighter and a darker image.
    pub speed_up: f32,
    pub speed_down: f32,
}

impl AutoExposure {
    pub const DEFAULT: AutoExposure = AutoExposure {
        key: 0.18,
        min_ev100: -8.0,
        max_ev100: 18.0,
        speed_up: 3.0,
        speed_down: 1.0,
    };

    /// Pixels darker than this are left out of the average (in nits).
    pub const MIN_LUMINANCE: f32 = 1e-5;

    /// The EV100 that maps `average_luminance` (a geometric mean, nits) to `key`.
    pub fn target_ev100(&self, average_luminance: f32) -> f32 {
        if !(average_luminance > 0.0) {
            return self.min_ev100;
        }
        (average_luminance / (1.2 * self.key))
            .log2()
            .clamp(self.min_ev100, self.max_ev100)
    }

    /// One adaptation step from `current` towards `target` over `dt` seconds.
    pub fn adapt(&self, current: f32, target: f32, dt: f32) -> f32 {
        let speed = if target > current {
            self.speed_up
        } else {
            self.speed_down
        };
        current + (target - current) * (1.0 - (-dt.max(0.0) * speed).exp())
    }

    /// The geometric mean luminance of `pixels` (linear RGB radiance), over those above
    /// [`AutoExposure::MIN_LUMINANCE`]; 0 when none is.
    pub fn average_luminance<'a>(pixels: impl IntoIterator<Item = &'a [f32; 3]>) -> f32 {
        let (mut sum, mut n) = (0.0f64, 0u64);
        let bg = crate::shading::BACKGROUND;
        for p in pixels {
            let c = Vec3::from(*p);
            let y = luminance(c);
            if y > Self::MIN_LUMINANCE && (c - bg).abs().max_element() > 1e-6 {
                sum += y.log2() as f64;
                n += 1;
            }
        }
        if n == 0 {
            0.0
        } else {
            (sum / n as f64).exp2() as f32
        }
    }

    /// The EV100 this metering picks for a still `image` (what the GPU's first frame of
    /// a view picks for the same radiance).
    pub fn meter(&self, image: &crate::hdr::HdrImage) -> f32 {
        self.target_ev100(Self::average_luminance(&image.pixels))
    }
}

impl Default for AutoExposure {
    fn default() -> Self {
        AutoExposure::DEFAULT
    }
}

/// Rec. 709 luminance of linear RGB.
pub fn luminance(c: Vec3) -> f32 {
    c.dot(Vec3::new(0.2126, 0.7152, 0.0722))
}

/// `1 / (1.2 · 2^EV100)`: the multiplier of an EV100 (see [`Exposure`]).
pub fn ev100_to_multiplier(ev100: f32) -> f32 {
    1.0 / (1.2 * ev100.exp2())
}

/// The EV100 whose multiplier is `m`.
pub fn multiplier_to_ev100(m: f32) -> f32 {
    (1.0 / (1.2 * m)).log2()
}

impl Exposure {
    /// Auto exposure with the default metering.
    pub const AUTO: Exposure = Exposure::Auto(AutoExposure::DEFAULT);

    pub fn is_auto(&self) -> bool {
        matches!(self, Exposure::Auto(_))
    }

    /// The multiplier of a fixed exposure; `None` for auto.
    pub fn fixed_multiplier(&self) -> Option<f32> {
        match *self {
            Exposure::Manual(m) => Some(m),
            Exposure::Ev100(ev) => Some(ev100_to_multiplier(ev)),
            Exposure::Auto(_) => None,
        }
    }

    /// The multiplier for a still `image` of this view's pre-exposure radiance: fixed
    /// exposures ignore it, auto meters it ([`AutoExposure::meter`]).
    pub fn multiplier_for(&self, image: &crate::hdr::HdrImage) -> f32 {
        match *self {
            Exposure::Auto(a) => ev100_to_multiplier(a.meter(image)),
            _ => self.fixed_multiplier().expect("fixed"),
        }
    }

    /// `auto`, or a number: an EV100 (the CLI's `--exposure`).
    pub fn parse_ev100(s: &str) -> Option<Exposure> {
        if s == "auto" {
            return Some(Exposure::AUTO);
        }
        s.parse::<f32>()
            .ok()
            .filter(|v| v.is_finite())
            .map(Exposure::Ev100)
    }

    pub fn mode_name(&self) -> &'static str {
        match self {
            Exposure::Manual(_) => "manual",
            Exposure::Ev100(_) => "ev100",
            Exposure::Auto(_) => "auto",
        }
    }
}

impl Default for Exposure {
    fn default() -> Self {
        Exposure::Manual(1.0)
    }
}

/// Per-view settings a camera carries.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewSettings {
    pub debug_view: DebugView,
    /// What multiplies scene radiance before tonemapping ([`Exposure`]).
    pub exposure: Exposure,
    /// The curve from exposed radiance to display values.
    pub tonemap: Tonemap,
    /// Uniform ambient radiance, applied to the diffuse albedo (a stand-in for indirect light).
    pub ambient: Vec3,
    pub lighting: LightingMethod,
    /// Count light evaluations (all, and those inside the light's range) into the stats.
    /// Costs a little time, so timed runs leave it off.
    pub count_light_evaluations: bool,
    /// Forward methods shade the material as evaluated, at full precision, instead of as
    /// the G-buffer stores it: to measure what the G-buffer's encoding costs.
    pub exact_surface: bool,
    /// How shadow maps are filtered and how many fit.
    pub shadows: ShadowConfig,
    /// Post-process anti-aliasing of the display image, after tonemapping.
    pub anti_aliasing: AntiAliasing,
    /// What MLAA's and SMAA's edge detection looks at: display luma or scene depth.
    pub aa_edges: AaEdges,
    /// How blended (`alphaMode: BLEND`) surfaces are composited.
    pub transparency: Transparency,
    /// Count the HDR target's NaN and infinite pixels on the GPU into the stats
    /// (`nonfinite_pixels`); the frame then waits for the GPU. A debugging aid.
    pub count_nonfinite: bool,
    /// Screen-space ambient occlusion of the ambient and baked light.
    pub ambient_occlusion: AmbientOcclusion,
    /// Levels of detail and occlusion culling of the G-buffer's instances.
    pub geometry: GeometrySettings,
}

/// How the G-buffer pass reduces the geometry it draws.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct GeometrySettings {
    /// Draw each instance at the coarsest level of detail whose simplification error,
    /// projected to the screen, stays within `lod_error_px` (with hysteresis).
    pub lod: bool,
    /// The largest projected error of a chosen level, in pixels.
    pub lod_error_px: f32,
    /// Draw every instance at this level (clamped to its mesh's coarsest), whatever its
    /// size on screen: for tests and comparisons. Ignores `lod`.
    pub force_lod: Option<u32>,
    /// Two-phase occlusion culling on the GPU: draw the instances visible last frame,
    /// test the others against their depth, draw those not hidden. Exact whatever
    /// moves (an instance is culled only where the finished frame hides it); needs
    /// `INDIRECT_FIRST_INSTANCE` (otherwise everything is drawn and the stats say why).
    pub occlusion: bool,
}

impl GeometrySettings {
    /// Levels of detail and occlusion culling on: what `render` and the benches use
    /// unless told `--lod off` / `--occlusion off` (`lod = false` / `occlusion = false`).
    pub const REDUCED: GeometrySettings = GeometrySettings {
        lod: true,
        lod_error_px: 1.0,
        force_lod: None,
        occlusion: true,
    };
    /// Everything at full detail, nothing culled: the library's default, so that method
    /// comparisons draw exactly the file's geometry (only the G-buffer culls).
    pub const FULL: GeometrySettings = GeometrySettings {
        lod: false,
        lod_error_px: 1.0,
        force_lod: None,
        occlusion: false,
    };
}

impl Default for GeometrySettings {
    fn default() -> Self {
        GeometrySettings::FULL
    }
}

/// Ambient occlusion, as lamplight defines it for both the screen-space pass and the
/// reference renderer: at a surface point `p` with normal `n`,
///
/// `AO(p) = 1/π ∫_{n·ω>0} V_R(p, ω) (n·ω) dω`,
///
/// the cosine-weighted fraction of the hemisphere whose rays leave `p` without meeting
/// a surface within the distance `R` ([`AmbientOcclusion::radius`]). 1 is unoccluded.
/// It multiplies the material's own occlusion on the ambient stand-in and the baked
/// light, never direct light.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct AmbientOcclusion {
    pub mode: AoMode,
    /// `R` in metres (world space, projected to the screen per pixel).
    pub radius: f32,
    pub quality: AoQuality,
    /// Exponent on the visibility: 1 is the definition above, larger darkens.
    pub intensity: f32,
}

impl AmbientOcclusion {
    pub const DEFAULT: AmbientOcclusion = AmbientOcclusion {
        mode: AoMode::Auto,
        radius: 1.0,
        quality: AoQuality::High,
        intensity: 1.0,
    };

    /// SSAO at `radius` and `quality`, intensity 1; an error names a radius that is not a
    /// positive finite number.
    pub fn ssao(radius: f32, quality: AoQuality) -> Result<AmbientOcclusion, AoError> {
        AmbientOcclusion {
            mode: AoMode::Ssao,
            radius,
            quality,
            intensity: 1.0,
        }
        .validated()
    }

    /// `self`, or what makes it unusable.
    pub fn validated(self) -> Result<AmbientOcclusion, AoError> {
        if !(self.radius.is_finite() && self.radius > 0.0) {
            return Err(AoError::Radius(self.radius));
        }
        if !(self.intensity.is_finite() && self.intensity > 0.0) {
            return Err(AoError::Intensity(self.intensity));
        }
        Ok(self)
    }
}

impl Default for AmbientOcclusion {
    fn default() -> Self {
        AmbientOcclusion::DEFAULT
    }
}

/// Why an [`AmbientOcclusion`] setting cannot be used.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum AoError {
    #[error("ambient occlusion radius must be a positive number of metres, not {0}")]
    Radius(f32),
    #[error("ambient occlusion intensity must be a positive number, not {0}")]
    Intensity(f32),
    #[error("unknown ambient occlusion {what} `{given}`; one of: {options}")]
    Unknown {
        what: &'static str,
        given: String,
        options: String,
    },
}

/// Whether ambient occlusion is computed.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum AoMode {
    /// SSAO on a hardware GPU; off on a CPU adapter (lavapipe), where the high preset
    /// costs about half of a 720p frame (BENCHMARKS.md "Ambient occlusion").
    #[default]
    Auto,
    Off,
    /// Horizon-based screen-space AO from the depth buffer and G-buffer normals
    /// (GTAO, after XeGTAO), with a depth- and normal-aware denoise.
    Ssao,
}

impl AoMode {
    pub const ALL: [AoMode; 3] = [AoMode::Auto, AoMode::Off, AoMode::Ssao];

    pub fn name(self) -> &'static str {
        match self {
            AoMode::Auto => "auto",
            AoMode::Off => "off",
            AoMode::Ssao => "ssao",
        }
    }

    pub fn parse(s: &str) -> Result<AoMode, AoError> {
        AoMode::ALL
            .into_iter()
            .find(|v| v.name() == s)
            .ok_or_else(|| AoError::Unknown {
                what: "mode",
                given: s.into(),
                options: AoMode::ALL.map(|v| v.name()).join(", "),
            })
    }

    /// The mode a frame runs: [`AoMode::Auto`] chosen for the adapter.
    pub fn resolve(self, cpu_adapter: bool) -> AoMode {
        match self {
            AoMode::Auto if cpu_adapter => AoMode::Off,
            AoMode::Auto => AoMode::Ssao,
            other => other,
        }
    }
}

/// The SSAO preset: screen-space slices (directions) per pixel × depth samples per
/// side of each slice.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum AoQuality {
    /// 2 slices × 2 steps.
    Low,
    /// 2 slices × 4 steps.
    Medium,
    /// 3 slices × 8 steps.
    #[default]
    High,
    /// 6 slices × 8 steps.
    Ultra,
}

impl AoQuality {
    pub const ALL: [AoQuality; 4] = [
        AoQuality::Low,
        AoQuality::Medium,
        AoQuality::High,
        AoQuality::Ultra,
    ];

    pub fn name(self) -> &'static str {
        match self {
            AoQuality::Low => "low",
            AoQuality::Medium => "medium",
            AoQuality::High => "high",
            AoQuality::Ultra => "ultra",
        }
    }

    /// (slices, steps per side).
    pub fn slices_steps(self) -> (u32, u32) {
        match self {
            AoQuality::Low => (2, 2),
            AoQuality::Medium => (2, 4),
            AoQuality::High => (3, 8),
            AoQuality::Ultra => (6, 8),
        }
    }

    pub fn parse(s: &str) -> Result<AoQuality, AoError> {
        AoQuality::ALL
            .into_iter()
            .find(|v| v.name() == s)
            .ok_or_else(|| AoError::Unknown {
                what: "quality",
                given: s.into(),
                options: AoQuality::ALL.map(|v| v.name()).join(", "),
            })
    }
}

/// Anti-aliasing of the tonemapped display image (the `antialias` pass).
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum AntiAliasing {
    /// SMAA on a hardware GPU; off on a CPU adapter (lavapipe), where its three
    /// passes cost 12–17 % of a 720p frame (BENCHMARKS.md "Anti-aliasing").
    #[default]
    Auto,
    Off,
    /// FXAA 3.11-style: one pass, a luma edge search along the local gradient.
    Fxaa,
    /// Morphological AA (Reshetov 2009, as three GPU passes after Jimenez et al. 2011):
    /// luma edges, a search for each edge's run and the crossing edges at its ends, the
    /// area under the reconstructed silhouette, a blend with the neighbours.
    Mlaa,
    /// SMAA 1x (Jimenez et al. 2012): MLAA's passes with local contrast adaptation in
    /// the edge detection, diagonal patterns and sharp-corner preservation; the edge
    /// search reads two pixels per bilinear fetch and decodes the last one with a search
    /// texture, and the blend weights come from a precomputed area texture (both
    /// generated by `render::smaa_tables` on first use).
    Smaa,
    /// SMAA with the area computed in the shader from the same silhouette, and the edge
    /// search one pixel at a time (no textures).
    SmaaAnalytic,
}

/// The edge detection of MLAA and SMAA.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum AaEdges {
    /// Steps in display luma: every visible edge, shading and texture included.
    #[default]
    Luma,
    /// Steps in depth that no plane through either side explains: geometric edges only,
    /// found also between surfaces of the same colour, and blind to texture and shadow edges.
    Depth,
}

impl AaEdges {
    pub const ALL: [AaEdges; 2] = [AaEdges::Luma, AaEdges::Depth];

    pub fn name(self) -> &'static str {
        match self {
            AaEdges::Luma => "luma",
            AaEdges::Depth => "depth",
        }
    }

    pub fn parse(s: &str) -> Option<AaEdges> {
        AaEdges::ALL.into_iter().find(|v| v.name() == s)
    }
}

impl AntiAliasing {
    pub const ALL: [AntiAliasing; 6] = [
        AntiAliasing::Auto,
        AntiAliasing::Off,
        AntiAliasing::Fxaa,
        AntiAliasing::Mlaa,
        AntiAliasing::Smaa,
        AntiAliasing::SmaaAnalytic,
    ];

    pub fn name(self) -> &'static str {
        match self {
            AntiAliasing::Auto => "auto",
            AntiAliasing::Off => "off",
            AntiAliasing::Fxaa => "fxaa",
            AntiAliasing::Mlaa => "mlaa",
            AntiAliasing::Smaa => "smaa",
            AntiAliasing::SmaaAnalytic => "smaa-analytic",
        }
    }

    pub fn parse(s: &str) -> Option<AntiAliasing> {
        AntiAliasing::ALL.into_iter().find(|v| v.name() == s)
    }

    /// The mode a frame runs: [`AntiAliasing::Auto`] chosen for the adapter.
    pub fn resolve(self, cpu_adapter: bool) -> AntiAliasing {
        match self {
            AntiAliasing::Auto if cpu_adapter => AntiAliasing::Off,
            AntiAliasing::Auto => AntiAliasing::Smaa,
            other => other,
        }
    }
}

/// How the transparency pass composites blended surfaces over the lit opaque image.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum Transparency {
    /// Whole instances sorted back to front by the distance of their bounds' centre,
    /// blended in that order (premultiplied alpha): exact unless objects interpenetrate
    /// or overlap out of centre order.
    #[default]
    Sorted,
    /// Weighted blended order-independent transparency (McGuire & Bavoil 2013): no
    /// sort, an approximation of the order wherever layers overlap.
    Oit,
}

impl Transparency {
    pub const ALL: [Transparency; 2] = [Transparency::Sorted, Transparency::Oit];

    pub fn name(self) -> &'static str {
        match self {
            Transparency::Sorted => "sorted",
            Transparency::Oit => "oit",
        }
    }

    pub fn parse(s: &str) -> Option<Transparency> {
        Transparency::ALL.into_iter().find(|v| v.name() == s)
    }
}

/// How a shadow map is filtered.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum ShadowFilter {
    /// Shadow maps are neither rendered nor sampled.
    Off,
    /// One bilinear comparison (the four texels around the point, hardware PCF).
    Hard,
    /// Percentage-closer filtering: `taps` bilinear comparisons on a per-pixel rotated disk.
    Pcf,
    /// Percentage-closer soft shadows: a blocker search, then PCF over the penumbra a
    /// spherical light of the light's `radius` casts (PCF for lights without a radius).
    Pcss,
    /// PCSS for lights with a radius, PCF for the others.
    #[default]
    Auto,
}

impl ShadowFilter {
    pub const ALL: [ShadowFilter; 5] = [
        ShadowFilter::Off,
        ShadowFilter::Hard,
        ShadowFilter::Pcf,
        ShadowFilter::Pcss,
        ShadowFilter::Auto,
    ];

    pub fn name(self) -> &'static str {
        match self {
            ShadowFilter::Off => "off",
            ShadowFilter::Hard => "hard",
            ShadowFilter::Pcf => "pcf",
            ShadowFilter::Pcss => "pcss",
            ShadowFilter::Auto => "auto",
        }
    }

    pub fn parse(s: &str) -> Option<ShadowFilter> {
        ShadowFilter::ALL.into_iter().find(|v| v.name() == s)
    }
}

/// Frame-wide shadow settings (per-light switches are [`ShadowSettings`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadowConfig {
    pub filter: ShadowFilter,
    /// Filter taps for PCF and for PCSS's penumbra filter (1..=64); `None`: each
    /// filter's own default, [`ShadowConfig::PCF_TAPS`] or [`ShadowConfig::PCSS_TAPS`].
    pub taps: Option<u32>,
    /// Most shadow maps in a frame: a spot light takes 1, a point light 6, a directional
    /// light one per cascade. Lights beyond it, least important on screen first, lose
    /// their shadows (the stats list them).
    pub capacity: u32,
    /// Side of a shadow-atlas page in texels (a power of two; the largest block), and the
    /// most pages (texture layers) the atlas may open. Maps get power-of-two blocks
    /// from their light's on-screen size; when they cannot all fit, every light's
    /// blocks get smaller, then the least important lights lose their shadows.
    pub atlas_page: u32,
    pub atlas_pages: u32,
    /// Cascades of a directional light (1..=4).
    pub cascades: u32,
    /// Largest map resolution; lights asking for more are clamped to it.
    pub max_resolution: u32,
    /// Reuse a map while its light and the casters in its frustum are unchanged.
    /// Off, every map is drawn every frame (to time the drawing).
    pub cache: bool,
    /// Keep each map's static casters' depth ([`InstanceData::static_caster`]) in a
    /// static-depth atlas, so a map whose only moved casters are dynamic restores it and
    /// redraws just the dynamic ones. Off (or with `cache` off), such a map is drawn
    /// whole.
    pub static_cache: bool,
}

impl ShadowConfig {
    /// PCF's default taps.
    pub const PCF_TAPS: u32 = 16;
    /// PCSS's default penumbra taps: fewer than PCF's, since its four rim taps decide
    /// most pixels; against the area-light reference 8 are as accurate as 16
    /// (BENCHMARKS.md).
    pub const PCSS_TAPS: u32 = 8;

    /// The defaults: auto filter, each filter's default taps, 4096 maps, atlas pages of
    /// 4096² (at most 4), 4 cascades, at most 4096², cached (static casters apart).
    pub const DEFAULT: ShadowConfig = ShadowConfig {
        filter: ShadowFilter::Auto,
        taps: None,
        capacity: 4096,
        atlas_page: 4096,
        atlas_pages: 4,
        cascades: 4,
        max_resolution: 4096,
        cache: true,
        static_cache: true,
    };
}

impl Default for ShadowConfig {
    fn default() -> Self {
        ShadowConfig::DEFAULT
    }
}

/// Whether a light casts shadows, and at what shadow-map resolution.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ShadowSettings {
    pub enabled: bool,
    /// Texels along each side of the light's map (each face for point lights, each
    /// cascade for directional ones).
    pub resolution: u32,
}

impl ShadowSettings {
    /// No shadows (the default of every light).
    pub const OFF: ShadowSettings = ShadowSettings {
        enabled: false,
        resolution: 1024,
    };

    /// Shadows at `resolution`² texels per map.
    pub fn on(resolution: u32) -> ShadowSettings {
        ShadowSettings {
            enabled: true,
            resolution,
        }
    }
}

impl Default for ShadowSettings {
    fn default() -> Self {
        ShadowSettings::OFF
    }
}

impl Default for ViewSettings {
    fn default() -> Self {
        ViewSettings {
            debug_view: DebugView::Final,
            exposure: Exposure::Manual(1.0),
            tonemap: Tonemap::DEFAULT,
            ambient: Vec3::splat(0.03),
            lighting: LightingMethod::Auto,
            count_light_evaluations: false,
            exact_surface: false,
            shadows: ShadowConfig::DEFAULT,
            anti_aliasing: AntiAliasing::Auto,
            aa_edges: AaEdges::Luma,
            transparency: Transparency::Sorted,
            count_nonfinite: false,
            ambient_occlusion: AmbientOcclusion::DEFAULT,
            geometry: GeometrySettings::FULL,
        }
    }
}

/// The camera of a frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewData {
    pub world_from_view: Mat4,
    pub view_from_world: Mat4,
    /// Reverse-Z, infinite-far perspective.
    pub clip_from_view: Mat4,
    pub width: u32,
    pub height: u32,
    pub near: f32,
    pub yfov: f32,
    pub settings: ViewSettings,
}

impl ViewData {
    /// A view from a camera's world matrix (looking down its local -Z).
    pub fn new(
        world_from_view: Mat4,
        yfov: f32,
        near: f32,
        width: u32,
        height: u32,
        settings: ViewSettings,
    ) -> ViewData {
        let aspect = width.max(1) as f32 / height.max(1) as f32;
        ViewData {
            world_from_view,
            view_from_world: world_from_view.inverse(),
            clip_from_view: perspective_reverse_z(yfov, aspect, near),
            width,
            height,
            near,
            yfov,
            settings,
        }
    }

    pub fn from_camera(
        camera: &SceneCamera,
        width: u32,
        height: u32,
        settings: ViewSettings,
    ) -> ViewData {
        ViewData::new(
            camera.world,
            camera.yfov,
            camera.znear,
            width,
            height,
            settings,
        )
    }

    pub fn clip_from_world(&self) -> Mat4 {
        self.clip_from_view * self.view_from_world
    }

    pub fn position(&self) -> Vec3 {
        self.world_from_view.w_axis.truncate()
    }

    pub fn frustum(&self) -> Frustum {
        Frustum::from_clip_from_world(&self.clip_from_world())
    }
}

/// One drawable object: a mesh, its material and its world transform.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InstanceData {
    pub world: Mat4,
    pub mesh: MeshId,
    pub material: MaterialId,
    /// World-space bounds.
    pub bounds: Aabb,
    /// Entry of [`FrameData::lightmaps`] this (static) instance takes its baked light
    /// from; `None`: lit only by the lights.
    pub lightmap: Option<u32>,
    /// Its mobility as a shadow caster: a static caster (glTF node extras
    /// `{"lamplight_static": true}`, the ECS `StaticCaster`) is expected to stay put, so
    /// each shadow map keeps its static casters' depth apart and redraws only the
    /// dynamic ones over it when only they moved. A static caster may still move: the
    /// maps that see it then draw their static depth again.
    pub static_caster: bool,
}

impl InstanceData {
    pub fn new(assets: &Assets, mesh: MeshId, material: MaterialId, world: Mat4) -> InstanceData {
        let bounds = assets.meshes[mesh.0 as usize].bounds.transformed(&world);
        InstanceData {
            world,
            mesh,
            material,
            bounds,
            lightmap: None,
            static_caster: false,
        }
    }
}

/// Light type tags as the shaders see them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum LightType {
    Point = 0,
    Spot = 1,
    Directional = 2,
}

/// A light in world space, ready for shading.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightData {
    pub ty: LightType,
    pub position: Vec3,
    /// Unit direction the light travels (spot axis, sun direction).
    pub direction: Vec3,
    /// Linear colour times intensity (cd for point/spot, lux for directional).
    pub radiance: Vec3,
    /// Distance at which a point or spot light's contribution reaches exactly zero.
    pub range: f32,
    pub cos_inner: f32,
    pub cos_outer: f32,
    /// Emitter radius (0 = punctual).
    pub radius: f32,
    /// Whether the light casts shadows (off unless asked for).
    pub shadows: ShadowSettings,
    /// Its light is in the frame's lightmaps: lightmapped instances do not get it again
    /// (the others still do).
    pub baked: bool,
}

impl LightData {
    pub fn new(kind: &LightKind, world: &Mat4) -> LightData {
        let position = world.w_axis.truncate();
        let direction = world
            .transform_vector3(Vec3::NEG_Z)
            .try_normalize()
            .unwrap_or(Vec3::NEG_Z);
        match *kind {
            LightKind::Point {
                color,
                intensity,
                range,
                radius,
            } => LightData {
                ty: LightType::Point,
                position,
                direction,
                radiance: color * intensity,
                range,
                cos_inner: -1.0,
                cos_outer: -1.0,
                radius,
                shadows: ShadowSettings::OFF,
                baked: false,
            },
            LightKind::Spot {
                color,
                intensity,
                range,
                inner_angle,
                outer_angle,
                radius,
            } => {
                let outer = outer_angle.clamp(1e-4, std::f32::consts::FRAC_PI_2);
                let inner = inner_angle.clamp(0.0, outer - 1e-4);
                LightData {
                    ty: LightType::Spot,
                    position,
                    direction,
                    radiance: color * intensity,
                    range,
                    cos_inner: inner.cos(),
                    cos_outer: outer.cos(),
                    radius,
                    shadows: ShadowSettings::OFF,
                    baked: false,
                }
            }
            LightKind::Directional { color, illuminance } => LightData {
                ty: LightType::Directional,
                position,
                direction,
                radiance: color * illuminance,
                range: f32::INFINITY,
                cos_inner: -1.0,
                cos_outer: -1.0,
                radius: 0.0,
                shadows: ShadowSettings::OFF,
                baked: false,
            },
        }
    }

    /// Tight bounding sphere of the light's volume (the range sphere, or the spot
    /// cone's minimal sphere); `None` for directional lights, which reach everywhere.
    pub fn bounding_sphere(&self) -> Option<(Vec3, f32)> {
        match self.ty {
            LightType::Point => Some((self.position, self.range)),
            LightType::Spot => Some(crate::math::spot_cone_bounding_sphere(
                self.position,
                self.direction,
                self.range,
                self.cos_outer.clamp(-1.0, 1.0).acos(),
            )),
            LightType::Directional => None,
        }
    }
}

impl FrameData {
    /// Distances along the view axis to the nearest and farthest corners of the visible
    /// instances' bounds (clamped to the near plane, `far > near`): the span that cluster
    /// slicing divides.
    pub fn visible_depth_range(&self) -> (f32, f32) {
        let v = &self.view;
        let mut far = 2.0 * v.near;
        let mut near = f32::INFINITY;
        for &i in self.visible.iter() {
            let b = &self.instances[i as usize].bounds;
            if b.is_empty() {
                continue;
            }
            for corner in b.corners() {
                let d = -v.view_from_world.transform_point3(corner).z;
                far = far.max(d);
                near = near.min(d);
            }
        }
        // A box whose corners all lie ahead can still reach nearer between them only
        // if it straddles the view axis, which its nearest corner already bounds.
        let near = (near * 0.999).max(v.near);
        (near.min(far * 0.5), far * 1.001 + 1e-3)
    }
}

/// Everything the renderer needs for one frame.
#[derive(Clone, Debug)]
pub struct FrameData {
    pub view: ViewData,
    /// Shared, append-only asset store; the renderer uploads entries it has not seen.
    pub assets: Arc<Assets>,
    pub instances: Arc<Vec<InstanceData>>,
    /// Bumped whenever `instances` changes; equal generations mean equal contents.
    pub instances_generation: u64,
    /// Indices into `instances` that survived frustum culling.
    pub visible: Arc<Vec<u32>>,
    pub lights: Arc<Vec<LightData>>,
    pub lights_generation: u64,
    /// For each entry of `instances`, the indices into `lights` of the lights whose volume
    /// touches its bounds, ascending (see [`crate::lights`]).
    pub object_lights: Arc<ObjectLightLists>,
    /// Bumped whenever `object_lights` changes; equal generations mean equal lists.
    pub object_lights_generation: u64,
    /// Baked light for the instances whose [`InstanceData::lightmap`] is set.
    pub lightmaps: Option<Arc<FrameLightmaps>>,
    /// The sky and image-based light; `None`: the uniform ambient and background.
    pub environment: Option<Arc<crate::environment::Environment>>,
    /// Reflection probes captured at run time and shaded with (`crate::probes`); empty:
    /// no probe code is built.
    pub probes: Arc<Vec<crate::probes::ReflectionProbe>>,
}

/// One lightmap atlas: linear irradiance E (W/m², rgb; a unused), row-major from the
/// top-left texel.
#[derive(Clone, Debug, PartialEq)]
pub struct LightmapAtlas {
    pub width: u32,
    pub height: u32,
    pub texels: Vec<[f32; 4]>,
}

/// Where one lightmapped mesh finds its irradiance.
#[derive(Clone, Debug, PartialEq)]
pub struct LightmapEntry {
    /// Index into [`FrameLightmaps::atlases`].
    pub atlas: u32,
    /// Atlas UV (0,0 = top-left corner of the atlas) of every triangle corner, three per
    /// triangle in index order; its length is the mesh's index count.
    pub corner_uvs: Vec<[f32; 2]>,
}

/// How the renderer filters lightmap atlases.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum LightmapFilter {
    /// Between the four nearest texel centres (as `bake::bilinear`).
    #[default]
    Bilinear,
    /// Cubic B-spline over the 4 × 4 nearest texels (as `bake::bicubic`): smoother, it
    /// hides the texel grid of coarse lightmaps, at 4 bilinear taps.
    Bicubic,
}

/// Lightmaps as the renderer takes them: atlases and per-instance entries. Built from a
/// bake directory by [`crate::bake::load_frame_lightmaps`].
#[derive(Clone, Debug, PartialEq)]
pub struct FrameLightmaps {
    pub atlases: Vec<LightmapAtlas>,
    pub entries: Vec<LightmapEntry>,
    pub filter: LightmapFilter,
    /// Distinguishes lightmap sets; the renderer re-uploads when it changes.
    pub generation: u64,
    /// Reflection probes' cubes baked with the lightmaps: a frame probe of the same
    /// name and position is prefiltered from its baked cube instead of captured.
    pub probes: Vec<BakedProbeCube>,
}

/// A reflection probe's cube map baked offline (`lamplight bake`, see
/// [`crate::bake::probes`]), as the renderer takes it.
#[derive(Clone, Debug, PartialEq)]
pub struct BakedProbeCube {
    /// The probe's name ([`crate::probes::ReflectionProbe::name`]).
    pub name: String,
    /// Where the cube was baked from.
    pub position: Vec3,
    /// Side of the faces ([`crate::probes::CAPTURE_SIZE`]).
    pub size: u32,
    /// Mip 0 as f16 bits, RGBA per texel (alpha: the sky visibility), faces in KTX2
    /// order (+X, −X, +Y, −Y, +Z, −Z, the order wgpu's cube layers take), rows top first.
    pub texels: Arc<Vec<u16>>,
    /// The file it was read from, for the stats.
    pub file: String,
}

impl FrameData {
    /// A frame straight from a loaded scene, without an ECS world.
    pub fn from_scene(scene: &Scene, width: u32, height: u32, settings: ViewSettings) -> FrameData {
        let aspect = width.max(1) as f32 / height.max(1) as f32;
        let view = ViewData::from_camera(&scene.camera_for_aspect(aspect), width, height, settings);
        let mut is_static = vec![false; scene.instances.len()];
        for &k in &scene.static_instances {
            if let Some(s) = is_static.get_mut(k) {
                *s = true;
            }
        }
        let instances: Vec<InstanceData> = scene
            .instances
            .iter()
            .enumerate()
            .map(|(k, i)| InstanceData {
                static_caster: is_static[k],
                ..InstanceData::new(&scene.assets, i.mesh, i.material, i.world)
            })
            .collect();
        let frustum = view.frustum();
        let visible = (0..instances.len() as u32)
            .filter(|&i| frustum.intersects_aabb(&instances[i as usize].bounds))
            .collect();
        let mut lights: Vec<LightData> = scene
            .lights
            .iter()
            .map(|l| LightData::new(&l.kind, &l.world))
            .collect();
        for &(i, resolution) in &scene.shadow_lights {
            if let Some(l) = lights.get_mut(i) {
                l.shadows = ShadowSettings::on(resolution);
            }
        }
        let bounds: Vec<Aabb> = instances.iter().map(|i| i.bounds).collect();
        let mut builder = LightListBuilder::new();
        builder.rebuild(&bounds, &lights);
        FrameData {
            view,
            assets: Arc::new(scene.assets.clone()),
            instances: Arc::new(instances),
            instances_generation: next_generation(),
            visible: Arc::new(visible),
            lights: Arc::new(lights),
            lights_generation: next_generation(),
            object_lights: builder.shared(),
            object_lights_generation: next_generation(),
            lightmaps: None,
            environment: None,
            probes: Arc::new(scene.probes.clone()),
        }
    }

    /// This frame lit by `lightmaps`: `instances[i]` takes entry `entry_of_instance[i]`
    /// (`None`: not lightmapped) and the lights whose index is in `baked_lights` are
    /// flagged baked. Indices out of range are ignored.
    pub fn with_lightmaps(
        mut self,
        lightmaps: Arc<FrameLightmaps>,
        entry_of_instance: &[Option<u32>],
        baked_lights: &[usize],
    ) -> FrameData {
        let mut instances = (*self.instances).clone();
        for (i, inst) in instances.iter_mut().enumerate() {
            inst.lightmap = entry_of_instance
                .get(i)
                .copied()
                .flatten()
                .filter(|&e| (e as usize) < lightmaps.entries.len());
        }
        let mut lights = (*self.lights).clone();
        for (i, l) in lights.iter_mut().enumerate() {
            l.baked = baked_lights.contains(&i);
        }
        self.instances = Arc::new(instances);
        self.instances_generation = next_generation();
        self.lights = Arc::new(lights);
        self.lights_generation = next_generation();
        self.lightmaps = Some(lightmaps);
        self
    }

    /// This frame lit by `environment` (or by the uniform ambient again with `None`).
    pub fn with_environment(
        mut self,
        environment: Option<Arc<crate::environment::Environment>>,
    ) -> FrameData {
        self.environment = environment;
        self
    }

    /// This frame with `probes` (replacing any it had).
    pub fn with_probes(mut self, probes: Vec<crate::probes::ReflectionProbe>) -> FrameData {
        self.probes = Arc::new(probes);
        self
    }

    /// Whether any visible instance is lightmapped (and the lightmaps are present).
    pub fn has_lightmapped(&self) -> bool {
        self.lightmaps.is_some()
            && self
                .visible
                .iter()
                .any(|&i| self.instances[i as usize].lightmap.is_some())
    }
}
