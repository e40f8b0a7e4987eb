//! Shadow maps: square blocks of a shadow atlas (the pages of one Depth32Float texture
//! array, split by `render::shadow_atlas`), one render pass per page, which the
//! lighting passes sample (`shaders/common/shadows.wgsl`).
//!
//! A spot light takes one map (perspective), a point light six (cube faces with a
//! little overlap for the filter), a directional light one per cascade (orthographic,
//! fitted to bounding spheres of the view's depth slices and snapped to whole texels,
//! so it neither shimmers when the camera moves nor changes size when it rotates).
//! Matrices take camera-relative positions and are built in f64, so a scene far from
//! the origin shadows like one at it.
//!
//! [`ShadowPlanner::plan`] decides per light and map: skipped (filter off, volume
//! outside the view, no caster in it, over capacity: the least important lights on
//! screen go first), its block size (on-screen size, hysteresis) and block, then
//! [`ShadowPass`] reuses it (its block still holds the same light and casters) or
//! renders it.
//!
//! Static and dynamic casters are cached apart: a map whose casters are both static
//! (`InstanceData::static_caster`, the glTF node extras `lamplight_static`) and dynamic
//! keeps its static casters' depth in the same block of a static-depth atlas. When only
//! its dynamic casters moved, the block is restored from there over the texels they
//! covered when it was last drawn (wgpu copies depth only as whole subresources, so the
//! copy is a scissored draw writing `frag_depth`, `shaders/shadows/restore.wgsl`) and
//! only the dynamic casters are drawn over it; when
//! a static caster, the light or the map's projection changed, the static depth is
//! drawn again first. Reverse-Z with a `Greater` test keeps the nearest depth whatever
//! the order, so the result is the depth drawing every caster at once gives, bit for bit.

use crate::frame::{FrameData, LightData, LightType, ShadowConfig, ShadowFilter};
use crate::math::Frustum;
use crate::render::gpu_types::{GpuShadowMap, GpuShadowView};
use crate::render::graph::pass::{FramePlan, Pass, PassContext};
use crate::render::graph::{PassDecl, Resource};
use crate::render::scene_gpu::{GrowableBuffer, SceneGpu, VERTEX_STRIDE};
use crate::render::shader_lib::{ShaderVariant, create_module};
use crate::render::shadow_atlas::{AtlasAllocator, Block};
use crate::render::stats::{ShadowAtlasStats, ShadowMapState, ShadowMapStats};
use glam::{DMat4, DVec3, DVec4, Vec3};
use std::collections::HashMap;
use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};

pub const VARIANT: ShaderVariant = ShaderVariant::new("shadows/depth.wgsl", &[]);
pub const SHADOW_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// Filter codes as `shaders/common/shadows.wgsl` reads them.
pub const FILTER_HARD: u32 = 1;
pub const FILTER_PCF: u32 = 2;
pub const FILTER_PCSS: u32 = 3;

/// Spot lights wider than this (half angle) are shadowed like point lights (six faces).
const SPOT_MAX_HALF_ANGLE: f32 = 1.1;
/// Point-light faces cover a little more than 90° so filter taps near an edge find data.
const FACE_OVERLAP_TEXELS: f64 = 24.0;

/// Cube faces: (forward, up), in the order the shader picks them (+X, -X, +Y, -Y, +Z, -Z).
const FACES: [(DVec3, DVec3, &str); 6] = [
    (DVec3::X, DVec3::NEG_Y, "point +x"),
    (DVec3::NEG_X, DVec3::NEG_Y, "point -x"),
    (DVec3::Y, DVec3::Z, "point +y"),
    (DVec3::NEG_Y, DVec3::NEG_Z, "point -y"),
    (DVec3::Z, DVec3::NEG_Y, "point +z"),
    (DVec3::NEG_Z, DVec3::NEG_Y, "point -z"),
];

/// One map to be sampled this frame.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannedMap {
    pub light: u32,
    pub name: String,
    pub resolution: u32,
    /// Its atlas block; `None` when the map holds no caster (nothing to draw, every
    /// receiver is lit).
    pub block: Option<Block>,
    /// The casting instances whose bounds meet its frustum (and the light's volume): the
    /// only ones drawn into it.
    pub casters: Vec<u32>,
    /// The map's world-to-clip matrix in f64 (`gpu.clip_from_camera` is it for
    /// camera-relative positions).
    pub clip_from_world: DMat4,
    /// The map as the shader reads it (viewport and extent filled in with its block).
    pub gpu: GpuShadowMap,
    /// Equal keys mean equal depth contents.
    pub key: u64,
    /// When its casters are both static ([`crate::frame::InstanceData::static_caster`])
    /// and dynamic: the key of the static casters' depth alone (their meshes and
    /// transforms, the map's projection and resolution). Equal keys mean equal static
    /// depth, which the static-depth atlas then restores instead of drawing it again.
    pub static_key: Option<u64>,
}

impl PlannedMap {
    /// The map's frustum holds no caster: nothing to draw, every receiver is lit.
    pub fn empty(&self) -> bool {
        self.casters.is_empty()
    }
}

/// What the shadow pass does this frame.
#[derive(Clone, Debug, Default)]
pub struct ShadowPlan {
    pub maps: Vec<PlannedMap>,
    /// Per light (`LightShadow` in the shader): first map, map count, filter, taps, then
    /// for a directional light its cascades' view-depth splits as f32 bits (the
    /// shader picks a cascade without a loop).
    pub light_shadows: Vec<[u32; 8]>,
    /// The atlas: its pages, how full, the maps' resolutions.
    pub atlas: ShadowAtlasStats,
    /// Lights and maps that get no map, with the reason.
    pub skipped: Vec<ShadowMapStats>,
    /// Some light asked for shadows.
    pub any_requested: bool,
}

impl ShadowPlan {
    /// Whether the lighting shaders need the SHADOWS variant.
    pub fn samples(&self) -> bool {
        !self.maps.is_empty()
    }

    /// Where the maps start in the uniform shadow tables (`SHADOW_UBO`) and how many
    /// windows the tables take, or `None` when they do not fit (see
    /// [`super::SHADOW_TABLE_WINDOWS`]).
    pub fn uniform_layout(&self) -> Option<UniformTableLayout> {
        let per_window = super::SHADOW_WINDOW_ROWS / SHADOW_UBO_MAP_ROWS;
        let map_slot = (2 * self.light_shadows.len()).div_ceil(SHADOW_UBO_MAP_ROWS);
        let slots = map_slot + self.maps.len().max(1);
        let windows = slots.div_ceil(per_window);
        (windows <= super::SHADOW_TABLE_WINDOWS).then_some(UniformTableLayout {
            map_slot: map_slot as u32,
            windows: windows as u32,
        })
    }

    /// The uniform shadow tables' bytes as `layout` lays them out, up to the last row
    /// in use: light i's entry in rows 2i and 2i + 1 of window 0, map k in the 7 rows
    /// of slot `layout.map_slot + k` (a window holds 585 slots; none crosses windows):
    /// the matrix's columns, the viewport, the extent with the least caster depth
    /// (`split.x`) in w, the params.
    pub fn uniform_table(&self, layout: UniformTableLayout) -> Vec<u32> {
        let per_window = super::SHADOW_WINDOW_ROWS / SHADOW_UBO_MAP_ROWS;
        let slot_row = |s: usize| {
            (s / per_window) * super::SHADOW_WINDOW_ROWS + (s % per_window) * SHADOW_UBO_MAP_ROWS
        };
        let end = slot_row(layout.map_slot as usize + self.maps.len());
        let mut rows = vec![[0u32; 4]; end.max(2 * self.light_shadows.len())];
        for (i, e) in self.light_shadows.iter().enumerate() {
            rows[2 * i].copy_from_slice(&e[..4]);
            rows[2 * i + 1].copy_from_slice(&e[4..]);
        }
        let bits = |v: [f32; 4]| v.map(f32::to_bits);
        for (k, m) in self.maps.iter().enumerate() {
            let r = slot_row(layout.map_slot as usize + k);
            let g = &m.gpu;
            for c in 0..4 {
                rows[r + c] = bits(g.clip_from_camera[c]);
            }
            rows[r + 4] = bits(g.viewport);
            rows[r + 5] = bits([g.extent[0], g.extent[1], g.extent[2], g.split[0]]);
            rows[r + 6] = bits(g.params);
        }
        rows.into_iter().flatten().collect()
    }
}

/// Rows of 16 bytes a map takes in the uniform shadow tables (`ShadowMap` less its
/// unused fields: its least caster depth rides in the extent's w).
pub const SHADOW_UBO_MAP_ROWS: usize = 7;

/// Where the uniform shadow tables (`SHADOW_UBO`) put the maps: map 0's slot (view
/// flags y) and the windows in use (more than one: `SHADOW_WINDOWS`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UniformTableLayout {
    pub map_slot: u32,
    pub windows: u32,
}

fn light_name(l: &LightData) -> &'static str {
    match l.ty {
        LightType::Point => "point",
        LightType::Spot => "spot",
        LightType::Directional => "directional",
    }
}

fn hash_f32s(h: &mut DefaultHasher, v: &[f32]) {
    for x in v {
        x.to_bits().hash(h);
    }
}

fn light_hash(l: &LightData) -> u64 {
    let mut h = DefaultHasher::new();
    (l.ty as u32).hash(&mut h);
    hash_f32s(
        &mut h,
        &[
            l.position.x,
            l.position.y,
            l.position.z,
            l.direction.x,
            l.direction.y,
            l.direction.z,
            l.range,
            l.cos_outer,
            l.radius,
        ],
    );
    h.finish()
}

/// A stable basis looking along `fwd`: (right, up).
fn basis(fwd: DVec3) -> (DVec3, DVec3) {
    let reference = if fwd.y.abs() < 0.99 {
        DVec3::Y
    } else {
        DVec3::X
    };
    let right = fwd.cross(reference).normalize();
    (right, right.cross(fwd))
}

/// Reverse-Z, infinite-far perspective looking from `eye` along `fwd` (world, f64).
fn perspective(eye: DVec3, fwd: DVec3, up: DVec3, tan_half: f64, near: f64) -> DMat4 {
    let right = fwd.cross(up).normalize();
    let up = right.cross(fwd);
    let row = |v: DVec3, s: f64| DVec4::new(v.x * s, v.y * s, v.z * s, -v.dot(eye) * s);
    // x, y over the cone, w the distance along `fwd`, z the near plane: depth near / w.
    rows(
        row(right, 1.0 / tan_half),
        row(up, 1.0 / tan_half),
        DVec4::new(0.0, 0.0, 0.0, near),
        row(fwd, 1.0),
    )
}

fn rows(a: DVec4, b: DVec4, c: DVec4, d: DVec4) -> DMat4 {
    DMat4::from_cols(a, b, c, d).transpose()
}

/// Whether instance `i` casts shadows: blended (`alphaMode: BLEND`) ones do not.
fn casts(frame: &FrameData, i: usize) -> bool {
    let mats = &frame.assets.materials;
    let m = (frame.instances[i].material.0 as usize).min(mats.len().saturating_sub(1));
    !mats.get(m).is_some_and(|m| m.is_blended())
}

/// Per light: the casting instances whose bounds meet the light's volume; `None` when
/// there is none.
fn light_casters(frame: &FrameData, light: &LightData) -> Option<Vec<u32>> {
    let sphere = light.bounding_sphere();
    let mut list = Vec::new();
    for (i, inst) in frame.instances.iter().enumerate() {
        if inst.bounds.is_empty() || !casts(frame, i) {
            continue;
        }
        if let Some((c, r)) = sphere {
            let closest = c.clamp(inst.bounds.min, inst.bounds.max);
            if closest.distance_squared(c) > r * r {
                continue;
            }
        }
        list.push(i as u32);
    }
    (!list.is_empty()).then_some(list)
}

/// Those of `casters` whose bounds meet the frustum of `clip_from_world`.
fn frustum_casters(frame: &FrameData, casters: &[u32], clip_from_world: &DMat4) -> Vec<u32> {
    let f = Frustum::from_clip_from_world(&clip_from_world.as_mat4());
    casters
        .iter()
        .copied()
        .filter(|&k| f.intersects_aabb(&frame.instances[k as usize].bounds))
        .collect()
}

/// A hash of what a map's depth holds: `base` (light, resolution, map), its projection
/// and those of `casters` that `keep` picks (index, mesh, material, transform).
fn depth_key(
    frame: &FrameData,
    base: u64,
    casters: &[u32],
    clip_from_world: &DMat4,
    keep: impl Fn(u32) -> bool,
) -> u64 {
    let mut h = DefaultHasher::new();
    base.hash(&mut h);
    for x in clip_from_world.to_cols_array() {
        x.to_bits().hash(&mut h);
    }
    for &k in casters.iter().filter(|&&k| keep(k)) {
        let inst = &frame.instances[k as usize];
        k.hash(&mut h);
        inst.mesh.0.hash(&mut h);
        inst.material.0.hash(&mut h);
        hash_f32s(&mut h, &inst.world.to_cols_array());
    }
    h.finish()
}

/// On-screen importance of a light's volume: about its angular size from the camera.
fn importance(frame: &FrameData, light: &LightData) -> f32 {
    match light.bounding_sphere() {
        None => f32::INFINITY,
        Some((c, r)) => {
            let d = c.distance(frame.view.position());
            if d <= r { 1.0e6 } else { r / d }
        }
    }
}

/// Smallest atlas block (texels per side): a light far away still gets this much.
pub const MIN_BLOCK: u32 = 64;
/// Frames in a row a light must want one size step more (or less) before its block
/// changes size; wanting more than one step off changes it at once.
pub const HYSTERESIS_FRAMES: u32 = 8;

/// log2 of the block side a light wants: its requested resolution when it is directional
/// or the camera is in its volume, else about the pixels its volume spans on screen
/// (a face then gets about a texel per pixel of the volume's diameter).
fn wanted_log2(frame: &FrameData, light: &LightData, requested: u32) -> f32 {
    let full = (requested.max(1) as f32).log2();
    let Some((c, r)) = light.bounding_sphere() else {
        return full;
    };
    let d = c.distance(frame.view.position());
    if d <= r * 1.01 {
        return full;
    }
    let tan_angle = r / (d * d - r * r).sqrt();
    let tan_fov = (frame.view.yfov * 0.5).tan().max(1e-6);
    let px = 2.0 * tan_angle / (2.0 * tan_fov) * frame.view.height.max(1) as f32;
    px.max(1.0).log2().min(full)
}

/// A light's place in the atlas between frames.
#[derive(Clone, Debug, Default)]
struct LightSlot {
    /// Block side now (a power of two; 0 before the first frame).
    size: u32,
    /// Frames in a row the wanted size was one step above (+) or below (-) `size`.
    pending: i32,
    /// Per map (face, cascade): its block.
    blocks: Vec<Option<Block>>,
}

impl LightSlot {
    /// Applies this frame's wanted size (log2) with hysteresis; returns the block side.
    fn settle(&mut self, wanted: f32, min: u32, max: u32) -> u32 {
        let lo = min.trailing_zeros() as f32;
        let hi = max.trailing_zeros() as f32;
        let target = 1u32 << (wanted.round().clamp(lo, hi) as u32);
        if self.size == 0 {
            self.size = target;
        }
        let current = (self.size.trailing_zeros() as f32).clamp(lo, hi);
        if target == self.size {
            self.pending = 0;
        } else if (wanted.clamp(lo, hi) - current).abs() >= 1.5 {
            self.size = target;
            self.pending = 0;
        } else {
            let dir = if target > self.size { 1 } else { -1 };
            self.pending = if self.pending.signum() == dir {
                self.pending + dir
            } else {
                dir
            };
            if self.pending.unsigned_abs() >= HYSTERESIS_FRAMES {
                self.size = target;
                self.pending = 0;
            }
        }
        self.size = self.size.clamp(min, max);
        self.size
    }

    fn release(&mut self, alloc: &mut AtlasAllocator, held: &mut HashMap<Block, Held>) {
        for b in self.blocks.drain(..).flatten() {
            alloc.free(b);
            held.remove(&b);
        }
    }
}

/// What one block holds: the key of the map last drawn into it, the static key of the
/// static casters' depth last drawn into the same block of the static-depth atlas, and
/// the texels (block-local x0, y0, x1, y1) outside which the two blocks are equal: where
/// the map's dynamic casters were drawn, or the whole block when it was drawn whole.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Held {
    pub(crate) live: u64,
    pub(crate) static_depth: Option<u64>,
    pub(crate) dirty: [u32; 4],
}

/// The texels of map `m` (block-local x0, y0, x1, y1, one texel of margin) its dynamic
/// casters' bounds cover; the whole map when a corner is behind the light or not finite.
fn dynamic_rect(frame: &FrameData, m: &PlannedMap) -> [u32; 4] {
    let res = m.resolution as f64;
    let whole = [0, 0, m.resolution, m.resolution];
    let (mut lo, mut hi) = (glam::DVec2::INFINITY, glam::DVec2::NEG_INFINITY);
    for &k in &m.casters {
        let inst = &frame.instances[k as usize];
        if inst.static_caster {
            continue;
        }
        let (a, b) = (inst.bounds.min.as_dvec3(), inst.bounds.max.as_dvec3());
        for c in 0..8 {
            let p = DVec3::new(
                if c & 1 == 0 { a.x } else { b.x },
                if c & 2 == 0 { a.y } else { b.y },
                if c & 4 == 0 { a.z } else { b.z },
            );
            let q = m.clip_from_world * p.extend(1.0);
            // Framebuffer y runs down, clip y up.
            let t = glam::DVec2::new(q.x / q.w * 0.5 + 0.5, 0.5 - q.y / q.w * 0.5) * res;
            if !(q.w > 0.0) || !t.is_finite() {
                return whole;
            }
            lo = lo.min(t);
            hi = hi.max(t);
        }
    }
    if lo.x > hi.x {
        return [0; 4];
    }
    let c = |v: f64| v.clamp(0.0, res) as u32;
    [
        c(lo.x.floor() - 1.0),
        c(lo.y.floor() - 1.0),
        c(hi.x.ceil() + 1.0),
        c(hi.y.ceil() + 1.0),
    ]
}

/// The shadow atlas's state between frames: block allocations, each light's size with its
/// hysteresis, and what each block holds (for caching).
#[derive(Debug)]
pub struct ShadowPlanner {
    alloc: AtlasAllocator,
    slots: HashMap<u32, LightSlot>,
    /// Per allocated block: what it holds in the atlas and in the static-depth atlas. A
    /// freed block loses its entry, so a block is reused only while it stayed with its
    /// map since the drawing.
    pub(crate) held: HashMap<Block, Held>,
    max_layer_size: u32,
    max_layers: u32,
}

impl ShadowPlanner {
    /// An empty atlas for a device whose textures reach `max_layer_size` texels and
    /// `max_layers` layers; the page size and page count come from the frame's
    /// [`ShadowConfig`] (within those limits).
    pub fn new(max_layer_size: u32, max_layers: u32) -> ShadowPlanner {
        let cfg = ShadowConfig::DEFAULT;
        let max_layer_size = max_layer_size.max(MIN_BLOCK);
        ShadowPlanner {
            alloc: AtlasAllocator::new(
                cfg.atlas_page.min(max_layer_size),
                MIN_BLOCK,
                cfg.atlas_pages.clamp(1, max_layers.max(1)),
            ),
            slots: HashMap::new(),
            held: HashMap::new(),
            max_layer_size,
            max_layers: max_layers.max(1),
        }
    }

    /// The block allocator (pages opened, texels used).
    pub fn allocator(&self) -> &AtlasAllocator {
        &self.alloc
    }

    /// Starts over with `page` and `pages` (a changed [`ShadowConfig`]): every block is freed.
    fn reconfigure(&mut self, page: u32, pages: u32) {
        let page = page.clamp(MIN_BLOCK, self.max_layer_size);
        let pages = pages.clamp(1, self.max_layers);
        let same_page =
            AtlasAllocator::new(page, MIN_BLOCK, 1).page_size() == self.alloc.page_size();
        if !same_page || pages != self.alloc.max_pages() {
            self.alloc = AtlasAllocator::new(page, MIN_BLOCK, pages);
            self.slots.clear();
            self.held.clear();
        }
    }

    /// Forgets what every block holds (the texture was recreated).
    pub(crate) fn forget_contents(&mut self) {
        self.held.clear();
    }

    /// Decides every shadow map of the frame (see the module docs): which lights get maps,
    /// at what size, in which blocks. Whether a planned map is reused is
    /// [`ShadowPass::run`]'s call, by the keys its blocks hold.
    pub fn plan(&mut self, frame: &FrameData) -> ShadowPlan {
        let cfg = frame.view.settings.shadows;
        self.reconfigure(cfg.atlas_page, cfg.atlas_pages);
        let page = self.alloc.page_size();
        let mut out = ShadowPlan {
            light_shadows: vec![[0; 8]; frame.lights.len().max(1)],
            ..Default::default()
        };
        let frustum = frame.view.frustum();
        let mut candidates: Vec<(u32, f32, u32, Vec<u32>)> = Vec::new();
        for (li, light) in frame.lights.iter().enumerate() {
            if !light.shadows.enabled {
                continue;
            }
            out.any_requested = true;
            out.atlas.lights_asked += 1;
            let skip = |reason: String| ShadowMapStats {
                light: li as u32,
                map: "light".into(),
                resolution: light.shadows.resolution,
                state: ShadowMapState::Skipped,
                reason: Some(reason),
                block: None,
            };
            if cfg.filter == ShadowFilter::Off {
                out.skipped.push(skip("the shadow filter is off".into()));
                continue;
            }
            let finite = light.position.is_finite()
                && light.direction.is_finite()
                && light.direction != Vec3::ZERO
                && (light.ty == LightType::Directional || (light.range > 0.0));
            if !finite {
                out.skipped.push(skip(
                    "the light's position, direction or range is invalid".into(),
                ));
                continue;
            }
            if let Some((c, r)) = light.bounding_sphere()
                && !frustum.intersects_sphere(c, r)
            {
                out.skipped
                    .push(skip("the light's volume is outside the view".into()));
                continue;
            }
            let Some(list) = light_casters(frame, light) else {
                out.skipped
                    .push(skip("no shadow caster in the light's volume".into()));
                continue;
            };
            let layers = match light.ty {
                LightType::Directional => cfg.cascades.clamp(1, 4),
                LightType::Spot if light.cos_outer.acos() <= SPOT_MAX_HALF_ANGLE => 1,
                _ => 6,
            };
            candidates.push((li as u32, importance(frame, light), layers, list));
        }
        candidates.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));

        // Sizes: each light's wanted size with hysteresis, then, if they cannot all fit,
        // every light a step smaller until they do (not below the smallest block).
        let requested = |li: u32| {
            frame.lights[li as usize]
                .shadows
                .resolution
                .clamp(16, cfg.max_resolution.min(page))
        };
        let live: std::collections::HashSet<u32> = candidates.iter().map(|c| c.0).collect();
        let alloc = &mut self.alloc;
        let held = &mut self.held;
        self.slots.retain(|li, slot| {
            let keep = live.contains(li);
            if !keep {
                slot.release(alloc, held);
            }
            keep
        });
        let mut sizes: Vec<u32> = candidates
            .iter()
            .map(|c| {
                let req = requested(c.0);
                let max = alloc.block_size(req).unwrap_or(page);
                let min = MIN_BLOCK.min(max);
                let wanted = wanted_log2(frame, &frame.lights[c.0 as usize], req);
                self.slots.entry(c.0).or_default().settle(wanted, min, max)
            })
            .collect();
        let budget = alloc.capacity_texels() * 9 / 10;
        let area = |sizes: &[u32], shift: u32| -> u64 {
            candidates
                .iter()
                .zip(sizes)
                .map(|(c, &s)| c.2 as u64 * ((s >> shift).max(MIN_BLOCK.min(s)) as u64).pow(2))
                .sum()
        };
        let shift = (0..8).find(|&k| area(&sizes, k) <= budget).unwrap_or(8);
        for s in &mut sizes {
            *s = (*s >> shift).max(MIN_BLOCK.min(*s));
        }
        out.atlas.downscaled_levels = shift;

        // Blocks: lights that changed size give theirs back first, then each light in
        // order of importance keeps or gets its blocks (smaller ones when full).
        for (c, &s) in candidates.iter().zip(&sizes) {
            let slot = self.slots.get_mut(&c.0).expect("settled above");
            if slot.blocks.iter().flatten().any(|b| b.size != s)
                || slot.blocks.len() != c.2 as usize
            {
                slot.release(alloc, held);
            }
        }
        let mut next_map = 0u32;
        for (rank, ((li, _, layers, list), &size)) in candidates.iter().zip(&sizes).enumerate() {
            let (li, layers) = (*li, *layers);
            let light = &frame.lights[li as usize];
            let over = |why: String| ShadowMapStats {
                light: li,
                map: "light".into(),
                resolution: light.shadows.resolution,
                state: ShadowMapState::Skipped,
                reason: Some(format!(
                    "over capacity: {why}; this {} light ranks {} of {} by on-screen size",
                    light_name(light),
                    rank + 1,
                    candidates.len()
                )),
                block: None,
            };
            if next_map + layers > cfg.capacity {
                out.skipped.push(over(format!(
                    "{} maps at most, and it needs {layers} more",
                    cfg.capacity
                )));
                continue;
            }
            let req = requested(li);
            let slot = self.slots.get_mut(&li).expect("settled above");
            let mut placed = None;
            let mut s = size;
            loop {
                let res = if Some(s) == alloc.block_size(req) {
                    req
                } else {
                    s.min(req)
                };
                let mut maps = light_maps(frame, light, li, res, layers, list);
                slot.blocks.resize(maps.len(), None);
                let mut ok = true;
                for (m, b) in maps.iter_mut().zip(slot.blocks.iter_mut()) {
                    // A map without casters needs no block; one of the wrong size a new one.
                    if m.casters.is_empty() || b.is_some_and(|b| b.size != s) {
                        if let Some(old) = b.take() {
                            alloc.free(old);
                            held.remove(&old);
                        }
                    }
                    if m.casters.is_empty() {
                        continue;
                    }
                    if b.is_none() {
                        *b = alloc.allocate(s);
                    }
                    match b {
                        Some(blk) => m.block = Some(*blk),
                        None => ok = false,
                    }
                }
                if ok {
                    // A light squeezed into smaller blocks keeps that size (and its
                    // cache) until its hysteresis asks for another.
                    slot.size = s << shift;
                    placed = Some(maps);
                    break;
                }
                slot.release(alloc, held);
                if s / 2 < MIN_BLOCK.min(size) {
                    break;
                }
                s /= 2;
            }
            let Some(maps) = placed else {
                out.skipped.push(over(format!(
                    "the atlas's {} pages of {page}² have no free block of {}² left",
                    alloc.max_pages(),
                    MIN_BLOCK.min(size)
                )));
                continue;
            };
            let filter = match (cfg.filter, light.radius > 0.0) {
                (ShadowFilter::Hard, _) => FILTER_HARD,
                (ShadowFilter::Pcf, _) | (ShadowFilter::Auto, false) => FILTER_PCF,
                _ => FILTER_PCSS,
            };
            let first = out.maps.len() as u32;
            for mut m in maps {
                if let Some(b) = m.block {
                    let p = page as f32;
                    m.gpu.viewport = [
                        b.x as f32 / p,
                        b.y as f32 / p,
                        b.page as f32,
                        m.resolution as f32,
                    ];
                    m.gpu.extent = [m.resolution as f32 / p, b.x as f32, b.y as f32, 0.0];
                }
                *out.atlas.resolutions.entry(m.resolution).or_default() += 1;
                out.maps.push(m);
            }
            let default_taps = if filter == FILTER_PCSS {
                ShadowConfig::PCSS_TAPS
            } else {
                ShadowConfig::PCF_TAPS
            };
            let taps = cfg.taps.unwrap_or(default_taps).clamp(1, 64);
            let mut entry = [first, layers, filter, taps, 0, 0, 0, 0];
            for (k, m) in out.maps[first as usize..].iter().take(4).enumerate() {
                entry[4 + k] = m.gpu.split[3].to_bits();
            }
            out.light_shadows[li as usize] = entry;
            next_map += layers;
            out.atlas.lights_shadowed += 1;
        }
        out.atlas.page_size = page;
        out.atlas.pages = alloc.pages();
        out.atlas.max_pages = alloc.max_pages();
        out.atlas.texels_used = alloc.used_texels();
        out.atlas.texels_capacity = alloc.capacity_texels();
        out
    }
}

/// Decides every shadow map of one frame in a fresh atlas (see [`ShadowPlanner::plan`]).
pub fn plan(frame: &FrameData, max_layer_size: u32, max_layers: u32) -> ShadowPlan {
    ShadowPlanner::new(max_layer_size, max_layers).plan(frame)
}

/// The maps of one light at `res`, their blocks still to assign; `list` holds the casters
/// in the light's volume. A map's key covers the casters in its frustum only, so a
/// caster moving elsewhere in the volume leaves it cached (unless it changes the near
/// plane, which is in the projection).
fn light_maps(
    frame: &FrameData,
    light: &LightData,
    li: u32,
    res: u32,
    layers: u32,
    list: &[u32],
) -> Vec<PlannedMap> {
    let cam = frame.view.position().as_dvec3();
    let base_key = {
        let mut h = DefaultHasher::new();
        light_hash(light).hash(&mut h);
        res.hash(&mut h);
        h.finish()
    };
    let key_of = |k: usize, extra: &[f64]| {
        let mut h = DefaultHasher::new();
        base_key.hash(&mut h);
        k.hash(&mut h);
        for x in extra {
            x.to_bits().hash(&mut h);
        }
        h.finish()
    };
    let pos = light.position.as_dvec3();
    let fwd = light.direction.as_dvec3().normalize();
    let range = if light.range.is_finite() {
        light.range as f64
    } else {
        1.0e4
    };
    // Near plane: half way to the nearest caster's bounds, within range * [1e-5, 1e-2].
    // (The nearest caster is in the light's volume: every caster there is nearer than
    // any outside it.)
    let nearest = list
        .iter()
        .map(|&k| &frame.instances[k as usize])
        .map(|i| {
            light
                .position
                .clamp(i.bounds.min, i.bounds.max)
                .distance(light.position) as f64
        })
        .fold(f64::INFINITY, f64::min);
    let near = (0.5 * nearest).clamp(range * 1e-5, range * 1e-2).max(1e-30);
    // No blocker is nearer the light than the nearest caster: in a frustum whose sides
    // reach `tan_half`, its depth is at least its distance times the cosine of the
    // half-diagonal. PCSS searches for blockers only from there on.
    let nearest_depth = |tan_half: f64| {
        let d = nearest / (1.0 + 2.0 * tan_half * tan_half).sqrt();
        if d.is_finite() { d as f32 } else { 0.0 }
    };
    let radius = light.radius.max(0.0);
    let mut maps = Vec::new();
    let mut push =
        |name: String, clip_from_world: DMat4, params: [f32; 4], split: [f32; 4], key| {
            let casters = frustum_casters(frame, list, &clip_from_world);
            let is_static = |k: u32| frame.instances[k as usize].static_caster;
            let statics = casters.iter().filter(|&&k| is_static(k)).count();
            let static_key = (statics > 0 && statics < casters.len())
                .then(|| depth_key(frame, key, &casters, &clip_from_world, is_static));
            let key = depth_key(frame, key, &casters, &clip_from_world, |_| true);
            maps.push(PlannedMap {
                light: li,
                name,
                resolution: res,
                block: None,
                casters,
                clip_from_world,
                gpu: GpuShadowMap {
                    clip_from_camera: (clip_from_world * DMat4::from_translation(cam))
                        .as_mat4()
                        .to_cols_array_2d(),
                    viewport: [0.0; 4],
                    extent: [0.0; 4],
                    params,
                    split,
                },
                key,
                static_key,
            });
        };
    match (light.ty, layers) {
        (LightType::Spot, 1) => {
            let (_, up) = basis(fwd);
            let half = (light.cos_outer.clamp(-1.0, 1.0).acos() as f64).max(1e-3);
            let tan_half = half.tan() * (1.0 + 4.0 / res as f64);
            let m = perspective(pos, fwd, up, tan_half, near);
            let params = [
                0.0,
                near as f32,
                (2.0 * tan_half / res as f64) as f32,
                radius,
            ];
            let split = [nearest_depth(tan_half), 0.0, 0.0, 0.0];
            push("spot".into(), m, params, split, key_of(0, &[]));
        }
        (LightType::Directional, _) => {
            for (k, c) in cascades(frame, fwd, res, layers).into_iter().enumerate() {
                let params = [1.0, 0.0, c.texel as f32, 0.0];
                let key = key_of(k, &c.key);
                push(
                    format!("cascade {k}"),
                    c.clip_from_world,
                    params,
                    [0.0, 0.0, 0.0, c.split],
                    key,
                );
            }
        }
        _ => {
            let tan_half = res as f64 / (res as f64 - 2.0 * FACE_OVERLAP_TEXELS).max(1.0);
            for (k, (f, up, name)) in FACES.iter().enumerate() {
                let m = perspective(pos, *f, *up, tan_half, near);
                let params = [
                    0.0,
                    near as f32,
                    (2.0 * tan_half / res as f64) as f32,
                    radius,
                ];
                let split = [nearest_depth(tan_half), 0.0, 0.0, 0.0];
                push((*name).into(), m, params, split, key_of(k, &[]));
            }
        }
    }
    maps
}

struct Cascade {
    clip_from_world: DMat4,
    texel: f64,
    /// View depth up to which this cascade is used.
    split: f32,
    /// What besides the light and casters decides its contents.
    key: [f64; 6],
}

/// Cascades from the nearest to the farthest scene bounds: practical splits, each fitted to the
/// bounding sphere of its frustum slice (radius rounded up to a 1/16 octave step) and
/// snapped to whole texels in the light's basis.
fn cascades(frame: &FrameData, fwd: DVec3, res: u32, count: u32) -> Vec<Cascade> {
    let v = &frame.view;
    // The depth span from distances to the scene's bounds, which turning the camera does
    // not change (the visible depth range would, and with it every split and texel).
    let eye = v.position();
    let (mut near_d, mut far_d) = (f32::INFINITY, 0.0f32);
    for i in frame.instances.iter().filter(|i| !i.bounds.is_empty()) {
        let b = &i.bounds;
        near_d = near_d.min(eye.clamp(b.min, b.max).distance(eye));
        let far_corner = Vec3::select(eye.cmplt(b.center()), b.max, b.min);
        far_d = far_d.max(far_corner.distance(eye));
    }
    let tan_y = (v.yfov as f64 * 0.5).tan();
    let aspect = v.width.max(1) as f64 / v.height.max(1) as f64;
    let k2 = tan_y * tan_y * (1.0 + aspect * aspect);
    // A point at distance d in the view has depth at least d times the cosine of the
    // half diagonal, so nothing visible is nearer than this.
    let n = (v.near as f64)
        .max(near_d as f64 * 0.99 / (1.0 + k2).sqrt())
        .max(1e-4);
    // Round the far end up to a quarter octave so it does not move every frame.
    let far_raw = (far_d as f64).max(n * 2.0);
    let f = 2f64.powf((far_raw.log2() * 4.0).ceil() / 4.0);
    let cam = v.position().as_dvec3();
    let view_fwd = v
        .world_from_view
        .transform_vector3(Vec3::NEG_Z)
        .as_dvec3()
        .normalize();
    let (right, up) = basis(fwd);
    // Depth extent along the light: every caster's bounds.
    let mut zmin = f64::INFINITY;
    for (k, i) in frame.instances.iter().enumerate() {
        let b = &i.bounds;
        if b.is_empty() || !casts(frame, k) {
            continue;
        }
        for c in 0..8 {
            let p = DVec3::new(
                if c & 1 == 0 { b.min.x } else { b.max.x } as f64,
                if c & 2 == 0 { b.min.y } else { b.max.y } as f64,
                if c & 4 == 0 { b.min.z } else { b.max.z } as f64,
            );
            let z = p.dot(fwd);
            zmin = zmin.min(z);
        }
    }
    let lambda = 0.8;
    let split = |i: u32| {
        let t = i as f64 / count as f64;
        lambda * n * (f / n).powf(t) + (1.0 - lambda) * (n + (f - n) * t)
    };
    (0..count)
        .map(|i| {
            let (a, b) = (if i == 0 { n } else { split(i) }, split(i + 1));
            let zc = ((a + b) * (1.0 + k2) * 0.5).min(b);
            let r2 = ((zc - a).powi(2) + a * a * k2).max((b - zc).powi(2) + b * b * k2);
            let r_raw = r2.sqrt();
            let r = 2f64.powf((r_raw.log2() * 16.0).ceil() / 16.0) * (1.0 + 4.0 / res as f64);
            let texel = 2.0 * r / res as f64;
            let centre = cam + view_fwd * zc;
            let cu = (centre.dot(right) / texel).round() * texel;
            let cv = (centre.dot(up) / texel).round() * texel;
            let cz = centre.dot(fwd);
            let o = right * cu + up * cv + fwd * cz;
            // Depth: from the nearest caster (towards the light) to the sphere's far side.
            let z_near = zmin.min(cz - r) - texel;
            let z_far = (cz + r).max(z_near + texel);
            let depth = z_far - z_near;
            let row = |v: DVec3, s: f64| DVec4::new(v.x * s, v.y * s, v.z * s, -v.dot(o) * s);
            let zf = z_far - cz;
            let m = rows(
                row(right, 1.0 / r),
                row(up, 1.0 / r),
                DVec4::new(
                    -fwd.x / depth,
                    -fwd.y / depth,
                    -fwd.z / depth,
                    (zf + fwd.dot(o)) / depth,
                ),
                DVec4::new(0.0, 0.0, 0.0, 1.0),
            );
            Cascade {
                clip_from_world: m,
                texel,
                split: b as f32,
                key: [cu, cv, cz, r, z_near, z_far],
            }
        })
        .collect()
}

/// The shadow atlas texture (pages as array layers), the depth pipelines and the
/// resources the lighting passes bind.
#[derive(Debug)]
pub struct ShadowPass {
    pipeline: wgpu::RenderPipeline,
    /// Writes the far depth over one block (a map's viewport) before its casters.
    clear: wgpu::RenderPipeline,
    /// Copies one block of the static-depth atlas into the same block of the atlas
    /// (`shaders/shadows/restore.wgsl`), and its group's layout (one static page).
    restore: wgpu::RenderPipeline,
    restore_layout: wgpu::BindGroupLayout,
    /// Per block of a map with static and dynamic casters: the static casters' depth
    /// (same pages and blocks as the atlas); made when first needed.
    static_atlas: Option<StaticAtlas>,
    layout: wgpu::BindGroupLayout,
    /// Alpha-tested casters: `ALPHA_MASK`, group 1 the instance material group; built on
    /// first use.
    masked: Option<(wgpu::RenderPipeline, wgpu::BindGroupLayout)>,
    /// Per material: its material group, keyed by `SceneGpu::bindings_version`.
    material_groups: Option<(u64, Vec<wgpu::BindGroup>)>,
    casters: GrowableBuffer,
    casters_key: Option<(u64, usize, u64)>,
    /// (mesh, first slot, count, alpha-tested material) runs of the caster buffer, the
    /// opaque ones first.
    caster_draws: Vec<(u32, u32, u32, Option<u32>)>,
    /// Per instance: its slot in the caster buffer (`u32::MAX`: casts no shadow).
    slot_of: Vec<u32>,
    /// Per caster slot: its world bounds and largest axis scale (for its level).
    slot_bounds: Vec<(glam::Vec3, glam::Vec3, f32)>,
    /// Caster triangles drawn this frame, and at full detail.
    triangles: (u64, u64),
    /// Per drawn map, the slots of its casters, one map after the other.
    caster_ids: GrowableBuffer,
    views: wgpu::Buffer,
    views_capacity: u32,
    group: Option<(u64, wgpu::BindGroup)>,
    group_version: u64,
    atlas: wgpu::Texture,
    atlas_view: wgpu::TextureView,
    page_views: Vec<wgpu::TextureView>,
    page_size: u32,
    planner: ShadowPlanner,
    pub linear: wgpu::Sampler,
    pub maps: GrowableBuffer,
    pub light_shadows: GrowableBuffer,
    /// The uniform shadow tables (`SHADOW_UBO`): [`super::SHADOW_TABLE_WINDOWS`] windows
    /// of 64 KiB, written in frames that read them.
    pub table: wgpu::Buffer,
    /// Bumped when the atlas or a buffer the lighting passes bind is recreated.
    pub version: u64,
}

const VIEW_STRIDE: u64 = 256;

/// The restore pass's shader.
pub const RESTORE_VARIANT: ShaderVariant = ShaderVariant::new("shadows/restore.wgsl", &[]);

/// How a drawn map's block is filled.
#[derive(Clone, Copy, Debug)]
enum Fill {
    /// Far depth, then every caster.
    Whole,
    /// The static depth copied from the static-depth atlas over these block-local
    /// texels (where the block and the static depth differ), then the dynamic casters.
    Restore([u32; 4]),
    /// The static casters drawn into the static-depth atlas (this static key), then
    /// restored and the dynamic casters drawn over them.
    StaticFirst(u64),
}

/// One draw into a block: of map `map` (index into the drawn maps and the views),
/// into the static-depth atlas or the atlas, starting from a copy of the static depth
/// or the far depth, the caster slots `range` of the caster ids.
#[derive(Clone, Copy, Debug)]
struct Job {
    map: usize,
    into_static: bool,
    /// Texels (block-local x0, y0, x1, y1) the static depth is copied over first;
    /// `None`: the far depth over the whole block.
    restore: Option<[u32; 4]>,
    range: (u32, u32),
}

/// The static-depth atlas: a depth texture laid out like the shadow atlas, its pages as
/// attachments, and per page the restore pass's group reading it.
#[derive(Debug)]
struct StaticAtlas {
    _texture: wgpu::Texture,
    page_views: Vec<wgpu::TextureView>,
    groups: Vec<wgpu::BindGroup>,
}

impl StaticAtlas {
    fn new(device: &wgpu::Device, layout: &wgpu::BindGroupLayout, size: u32, layers: u32) -> Self {
        let (texture, _, page_views) =
            ShadowPass::pages(device, "static-depth atlas", size, layers);
        let groups = page_views
            .iter()
            .map(|v| {
                device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("shadows.restore"),
                    layout,
                    entries: &[wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::TextureView(v),
                    }],
                })
            })
            .collect();
        StaticAtlas {
            _texture: texture,
            page_views,
            groups,
        }
    }
}

/// How casters write a map: reverse-Z, nearer wins.
fn caster_depth() -> wgpu::DepthStencilState {
    wgpu::DepthStencilState {
        format: SHADOW_FORMAT,
        depth_write_enabled: Some(true),
        depth_compare: Some(wgpu::CompareFunction::Greater),
        stencil: Default::default(),
        bias: Default::default(),
    }
}

impl ShadowPass {
    pub fn new(device: &wgpu::Device) -> ShadowPass {
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shadows.depth"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::VERTEX,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: true,
                        min_binding_size: wgpu::BufferSize::new(size_of::<GpuShadowView>() as u64),
                    },
                    count: None,
                },
                super::storage_entry(1, wgpu::ShaderStages::VERTEX),
                super::storage_entry(2, wgpu::ShaderStages::VERTEX),
            ],
        });
        let module = create_module(device, &VARIANT);
        let pl = super::pipeline_layout(device, VARIANT.path, &[&layout]);
        let depth_pipeline = |label, entry, buffers: &[Option<wgpu::VertexBufferLayout>], depth| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&pl),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    buffers,
                },
                // Two-sided casters, as the reference's geometry is.
                primitive: wgpu::PrimitiveState::default(),
                depth_stencil: Some(depth),
                multisample: wgpu::MultisampleState::default(),
                fragment: None,
                multiview_mask: None,
                cache: None,
            })
        };
        let pipeline = depth_pipeline(
            VARIANT.path,
            "vs",
            &[Some(wgpu::VertexBufferLayout {
                array_stride: VERTEX_STRIDE,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &wgpu::vertex_attr_array![0 => Float32x3],
            })],
            caster_depth(),
        );
        let clear = depth_pipeline(
            "shadows/depth.wgsl (block clear)",
            "vs_clear",
            &[],
            wgpu::DepthStencilState {
                depth_compare: Some(wgpu::CompareFunction::Always),
                ..caster_depth()
            },
        );
        let sampler = |label, filter| {
            device.create_sampler(&wgpu::SamplerDescriptor {
                label: Some(label),
                address_mode_u: wgpu::AddressMode::ClampToEdge,
                address_mode_v: wgpu::AddressMode::ClampToEdge,
                mag_filter: filter,
                min_filter: filter,
                // Reverse-Z: lit where the receiver is at least as near the light.
                compare: Some(wgpu::CompareFunction::GreaterEqual),
                ..Default::default()
            })
        };
        let storage = wgpu::BufferUsages::STORAGE;
        let (atlas, atlas_view, page_views) = Self::pages(device, "shadow atlas", 1, 1);
        let restore_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shadows.restore"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Depth,
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
                count: None,
            }],
        });
        let restore = {
            let module = create_module(device, &RESTORE_VARIANT);
            let pl = super::pipeline_layout(device, RESTORE_VARIANT.path, &[&restore_layout]);
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(RESTORE_VARIANT.path),
                layout: Some(&pl),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some("vs"),
                    compilation_options: Default::default(),
                    buffers: &[],
                },
                primitive: wgpu::PrimitiveState::default(),
                depth_stencil: Some(wgpu::DepthStencilState {
                    depth_compare: Some(wgpu::CompareFunction::Always),
                    ..caster_depth()
                }),
                multisample: wgpu::MultisampleState::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some("fs"),
                    compilation_options: Default::default(),
                    targets: &[],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let limits = device.limits();
        ShadowPass {
            pipeline,
            clear,
            restore,
            restore_layout,
            static_atlas: None,
            layout,
            casters: GrowableBuffer::new(device, "shadow casters", storage),
            casters_key: None,
            caster_draws: Vec::new(),
            slot_of: Vec::new(),
            slot_bounds: Vec::new(),
            triangles: (0, 0),
            caster_ids: GrowableBuffer::new(device, "shadow caster ids", storage),
            masked: None,
            material_groups: None,
            views: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("shadow views"),
                size: VIEW_STRIDE,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            views_capacity: 1,
            group: None,
            group_version: 0,
            atlas,
            atlas_view,
            page_views,
            page_size: 1,
            planner: ShadowPlanner::new(
                limits.max_texture_dimension_2d,
                limits.max_texture_array_layers,
            ),
            linear: sampler("shadow pcf", wgpu::FilterMode::Linear),
            maps: GrowableBuffer::new(device, "shadow maps", storage),
            light_shadows: GrowableBuffer::new(device, "light shadows", storage),
            table: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("shadow tables (uniform)"),
                size: (super::SHADOW_TABLE_WINDOWS * super::SHADOW_WINDOW_ROWS * 16) as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            version: 1,
        }
    }

    fn pages(
        device: &wgpu::Device,
        label: &str,
        size: u32,
        layers: u32,
    ) -> (wgpu::Texture, wgpu::TextureView, Vec<wgpu::TextureView>) {
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d {
                width: size,
                height: size,
                depth_or_array_layers: layers,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: SHADOW_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        let all = texture.create_view(&wgpu::TextureViewDescriptor {
            dimension: Some(wgpu::TextureViewDimension::D2Array),
            ..Default::default()
        });
        let page_views = (0..layers)
            .map(|l| {
                texture.create_view(&wgpu::TextureViewDescriptor {
                    dimension: Some(wgpu::TextureViewDimension::D2),
                    base_array_layer: l,
                    array_layer_count: Some(1),
                    ..Default::default()
                })
            })
            .collect();
        (texture, all, page_views)
    }

    /// The whole atlas, as the lighting passes sample it.
    pub fn atlas_view(&self) -> &wgpu::TextureView {
        &self.atlas_view
    }

    /// The frame's shadow plan: sizes, blocks (allocated here, kept between frames).
    pub fn plan(&mut self, frame: &FrameData) -> ShadowPlan {
        self.planner.plan(frame)
    }

    /// Writes the tables the lighting passes read (every frame: they are small) and
    /// renders the maps whose block does not already hold them (restoring the static
    /// casters' depth where only dynamic casters moved). Returns the stats of every
    /// planned map, the bytes uploaded and the maps whose static depth was drawn.
    fn run(&mut self, cx: &mut PassContext<'_>) -> (Vec<ShadowMapStats>, u64, u32) {
        let mut bytes = 0u64;
        let alloc = self.planner.allocator();
        let (size, layers) = (alloc.page_size(), alloc.pages().max(1));
        if size != self.page_size || layers > self.page_views.len() as u32 {
            let (t, v, l) = Self::pages(cx.device, "shadow atlas", size, layers);
            self.atlas = t;
            self.atlas_view = v;
            self.page_views = l;
            self.page_size = size;
            self.static_atlas = None;
            self.planner.forget_contents();
            self.version += 1;
        }
        // Lighting tables.
        let mut gpu: Vec<GpuShadowMap> = cx.plan.shadows.maps.iter().map(|m| m.gpu).collect();
        if gpu.is_empty() {
            gpu.push(bytemuck::Zeroable::zeroed());
        }
        let grew = self
            .maps
            .write(cx.device, cx.queue, bytemuck::cast_slice(&gpu))
            | self.light_shadows.write(
                cx.device,
                cx.queue,
                bytemuck::cast_slice(&cx.plan.shadows.light_shadows),
            );
        if grew {
            self.version += 1;
        }
        bytes += (gpu.len() * size_of::<GpuShadowMap>() + cx.plan.shadows.light_shadows.len() * 32)
            as u64;
        // The same tables as uniform windows, in frames that read those.
        if cx.plan.flags.contains(&"SHADOW_UBO") {
            if let Some(layout) = cx.plan.shadows.uniform_layout() {
                let table = cx.plan.shadows.uniform_table(layout);
                cx.queue
                    .write_buffer(&self.table, 0, bytemuck::cast_slice(&table));
                bytes += table.len() as u64 * 4;
            }
        }
        bytes += self.upload_casters(cx);

        // Which maps to draw, and how each block is filled.
        let cfg = cx.plan.frame.view.settings.shadows;
        let instances = &cx.plan.frame.instances;
        let is_static = |i: u32| instances.get(i as usize).is_some_and(|x| x.static_caster);
        let mut stats = Vec::new();
        let mut draw: Vec<(&PlannedMap, Fill)> = Vec::new();
        let mut static_drawn = 0u32;
        for m in &cx.plan.shadows.maps {
            let Some(b) = m.block else {
                stats.push(ShadowMapStats {
                    light: m.light,
                    map: m.name.clone(),
                    resolution: m.resolution,
                    state: ShadowMapState::Skipped,
                    reason: Some(
                        "no shadow caster in this map's frustum: everything it covers is lit"
                            .into(),
                    ),
                    block: None,
                });
                continue;
            };
            let held = self.planner.held.get(&b).copied();
            let held_static = held.and_then(|h| h.static_depth);
            let (state, reason) = if cfg.cache && held.map(|h| h.live) == Some(m.key) {
                (
                    ShadowMapState::Reused,
                    "the light and the casters in its frustum are unchanged".to_string(),
                )
            } else {
                let why = match held {
                    None => "its block is new (the light got a map or changed size)",
                    Some(_) if !cfg.cache => "caching is off",
                    Some(_) => "the light or a caster in its volume moved",
                };
                let statics = m.casters.iter().filter(|&&i| is_static(i)).count();
                let dynamics = m.casters.len() - statics;
                match m.static_key.filter(|_| cfg.cache && cfg.static_cache) {
                    Some(k) if held_static == Some(k) => {
                        let r = held.map_or([0; 4], |h| h.dirty);
                        draw.push((m, Fill::Restore(r)));
                        let (w, h) = (r[2].saturating_sub(r[0]), r[3].saturating_sub(r[1]));
                        (
                            ShadowMapState::Restored,
                            format!(
                                "only dynamic casters in its frustum moved: the depth of its \
                                 {statics} static casters was copied from the static-depth \
                                 atlas over the {w}×{h} texels its dynamic casters had \
                                 covered, and its {dynamics} dynamic casters drawn over it"
                            ),
                        )
                    }
                    Some(k) => {
                        draw.push((m, Fill::StaticFirst(k)));
                        static_drawn += 1;
                        let what = if held_static.is_some() {
                            "the light, a static caster in its frustum or its projection \
                             changed: the depth of its"
                        } else {
                            "the static-depth atlas held none of it: the depth of its"
                        };
                        (
                            ShadowMapState::Rendered,
                            format!(
                                "{why}; {what} {statics} static casters was drawn into the \
                                 static-depth atlas and its {dynamics} dynamic casters over \
                                 a copy"
                            ),
                        )
                    }
                    None => {
                        draw.push((m, Fill::Whole));
                        (ShadowMapState::Rendered, why.to_string())
                    }
                }
            };
            stats.push(ShadowMapStats {
                light: m.light,
                map: m.name.clone(),
                resolution: m.resolution,
                state,
                reason: Some(reason),
                block: Some([b.page, b.x, b.y, b.size]),
            });
        }
        stats.extend(cx.plan.shadows.skipped.iter().cloned());
        if draw.is_empty() {
            return (stats, bytes, static_drawn);
        }
        // The jobs: a map drawn whole into its block; its static casters into the
        // static-depth atlas; the static depth copied into its block, then its dynamic
        // casters. Each job's casters are slots in caster-buffer order, so each run of
        // one mesh is one contiguous instance range.
        let mut ids: Vec<u32> = Vec::new();
        let mut jobs: Vec<Job> = Vec::with_capacity(draw.len());
        for (k, (m, fill)) in draw.iter().enumerate() {
            let mut job =
                |into_static: bool, restore: Option<[u32; 4]>, keep: &dyn Fn(u32) -> bool| {
                    let start = ids.len() as u32;
                    ids.extend(
                        m.casters
                            .iter()
                            .filter(|&&i| keep(i))
                            .filter_map(|&i| self.slot_of.get(i as usize).copied())
                            .filter(|&s| s != u32::MAX),
                    );
                    ids[start as usize..].sort_unstable();
                    jobs.push(Job {
                        map: k,
                        into_static,
                        restore,
                        range: (start, ids.len() as u32),
                    });
                };
            match fill {
                Fill::Whole => job(false, None, &|_| true),
                Fill::Restore(r) => job(false, Some(*r), &|i| !is_static(i)),
                Fill::StaticFirst(_) => {
                    let all = [0, 0, m.resolution, m.resolution];
                    job(true, None, &is_static);
                    job(false, Some(all), &|i| !is_static(i));
                }
            }
        }
        if ids.is_empty() {
            ids.push(0);
        }
        if self
            .caster_ids
            .write(cx.device, cx.queue, bytemuck::cast_slice(&ids))
        {
            self.group = None;
        }
        bytes += ids.len() as u64 * 4;
        if draw.len() as u32 > self.views_capacity {
            self.views_capacity = (draw.len() as u32).next_power_of_two();
            self.views = cx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("shadow views"),
                size: VIEW_STRIDE * self.views_capacity as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            self.group = None;
        }
        let cam = cx.plan.frame.view.position();
        let geometry = cx.plan.frame.view.settings.geometry;
        let (lod, lod_error) = (geometry.lod, geometry.lod_error_px);
        let mut data = vec![0u8; VIEW_STRIDE as usize * draw.len()];
        for (k, (m, _)) in draw.iter().enumerate() {
            let v = GpuShadowView {
                clip_from_camera: m.gpu.clip_from_camera,
                camera: cam.extend(0.0).to_array(),
            };
            let o = k * VIEW_STRIDE as usize;
            data[o..o + size_of::<GpuShadowView>()].copy_from_slice(bytemuck::bytes_of(&v));
        }
        cx.queue.write_buffer(&self.views, 0, &data);
        bytes += data.len() as u64;
        if self.group.is_none() {
            self.group_version += 1;
            let group = cx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("shadows.depth"),
                layout: &self.layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                            buffer: &self.views,
                            offset: 0,
                            size: wgpu::BufferSize::new(size_of::<GpuShadowView>() as u64),
                        }),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: self.casters.buffer.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: self.caster_ids.buffer.as_entire_binding(),
                    },
                ],
            });
            self.group = Some((self.group_version, group));
        }
        if self.caster_draws.iter().any(|d| d.3.is_some()) {
            self.prepare_masked(cx.device, cx.scene);
        }
        if jobs.iter().any(|j| j.into_static || j.restore.is_some()) && self.static_atlas.is_none()
        {
            self.static_atlas = Some(StaticAtlas::new(
                cx.device,
                &self.restore_layout,
                self.page_size,
                self.page_views.len() as u32,
            ));
        }
        let group = &self.group.as_ref().expect("built above").1;
        // One render pass per page, the static-depth atlas's first (the restores read
        // them), each map in its block's viewport: first the far depth or the copied
        // static depth over the block, then its casters.
        let page_of = |j: &Job| draw[j.map].0.block.map_or(0, |b| b.page);
        jobs.sort_by_key(|j| (!j.into_static, page_of(j)));
        let mut passes: Vec<(bool, u32)> =
            jobs.iter().map(|j| (j.into_static, page_of(j))).collect();
        passes.dedup();
        let span = cx.timer.span_slot("shadows");
        let last = passes.len().saturating_sub(1);
        for (pi, &(into_static, page)) in passes.iter().enumerate() {
            // Middle passes write no timestamp (wgpu wants at least one index per set).
            let timestamps = span.filter(|_| pi == 0 || pi == last).map(|(qs, s)| {
                wgpu::RenderPassTimestampWrites {
                    query_set: qs,
                    beginning_of_pass_write_index: (pi == 0).then_some(s * 2),
                    end_of_pass_write_index: (pi == last).then_some(s * 2 + 1),
                }
            });
            let target = if into_static {
                &self.static_atlas.as_ref().expect("made above").page_views[page as usize]
            } else {
                &self.page_views[page as usize]
            };
            let mut pass = cx.encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some(if into_static {
                    "static-depth atlas page"
                } else {
                    "shadow atlas page"
                }),
                color_attachments: &[],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: target,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Load,
                        store: wgpu::StoreOp::Store,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: timestamps,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            for j in jobs
                .iter()
                .filter(|j| j.into_static == into_static && page_of(j) == page)
            {
                let m = draw[j.map].0;
                let b = m.block.expect("drawn maps have blocks");
                let offset = [(j.map as u64 * VIEW_STRIDE) as u32];
                pass.set_viewport(
                    b.x as f32,
                    b.y as f32,
                    m.resolution as f32,
                    m.resolution as f32,
                    0.0,
                    1.0,
                );
                match j.restore {
                    Some(r) => {
                        // Only where the block and the static depth differ.
                        if r[2] > r[0] && r[3] > r[1] {
                            let statics = self.static_atlas.as_ref().expect("made above");
                            pass.set_scissor_rect(b.x + r[0], b.y + r[1], r[2] - r[0], r[3] - r[1]);
                            pass.set_pipeline(&self.restore);
                            pass.set_bind_group(0, &statics.groups[page as usize], &[]);
                            pass.draw(0..3, 0..1);
                        }
                        pass.set_scissor_rect(b.x, b.y, m.resolution, m.resolution);
                    }
                    None => {
                        pass.set_scissor_rect(b.x, b.y, m.resolution, m.resolution);
                        pass.set_pipeline(&self.clear);
                        pass.set_bind_group(0, group, &offset);
                        pass.draw(0..3, 0..1);
                    }
                }
                pass.set_pipeline(&self.pipeline);
                pass.set_bind_group(0, group, &offset);
                let mut opaque = true;
                let (start, end) = j.range;
                let slots = &ids[start as usize..end as usize];
                for &(mesh, first, count, masked) in &self.caster_draws {
                    // This job's casters of the run: a contiguous range of its sorted slots.
                    let a = slots.partition_point(|&s| s < first);
                    let z = slots.partition_point(|&s| s < first + count);
                    if a == z {
                        continue;
                    }
                    let mesh = &cx.scene.meshes[mesh as usize];
                    if mesh.index_count == 0 {
                        continue;
                    }
                    if let (Some(mat), Some((pipeline, _)), Some((_, groups))) =
                        (masked, &self.masked, &self.material_groups)
                    {
                        let Some(g) = groups.get(mat as usize) else {
                            continue;
                        };
                        if opaque {
                            pass.set_pipeline(pipeline);
                            pass.set_bind_group(0, group, &offset);
                            opaque = false;
                        }
                        pass.set_bind_group(1, g, &[]);
                    }
                    pass.set_vertex_buffer(0, mesh.vertices.slice(..));
                    pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
                    let base = start + a as u32;
                    let level = if lod {
                        caster_level(
                            &mesh.lod_errors,
                            slots[a..z].iter().map(|&s| self.slot_bounds[s as usize]),
                            &m.clip_from_world.as_mat4(),
                            m.resolution,
                            lod_error,
                        )
                    } else {
                        0
                    };
                    let (first_index, index_count) = mesh.lods[level];
                    let n = (z - a) as u64;
                    self.triangles.0 += n * index_count as u64 / 3;
                    self.triangles.1 += n * mesh.index_count as u64 / 3;
                    pass.draw_indexed(
                        first_index..first_index + index_count,
                        0,
                        base..start + z as u32,
                    );
                }
            }
            drop(pass);
        }
        for (m, fill) in &draw {
            if let Some(b) = m.block {
                let kept = self.planner.held.get(&b).and_then(|h| h.static_depth);
                let (static_depth, dirty) = match fill {
                    Fill::StaticFirst(k) => (Some(*k), dynamic_rect(cx.plan.frame, m)),
                    Fill::Restore(_) => (kept, dynamic_rect(cx.plan.frame, m)),
                    // Drawn whole, with whatever static casters it has now.
                    Fill::Whole => (kept, [0, 0, m.resolution, m.resolution]),
                };
                self.planner.held.insert(
                    b,
                    Held {
                        live: m.key,
                        static_depth,
                        dirty,
                    },
                );
            }
        }
        (stats, bytes, static_drawn)
    }

    /// Uploads every casting instance's transform, grouped by mesh (when the instances
    /// changed), and notes each instance's slot; returns the bytes uploaded.
    fn upload_casters(&mut self, cx: &mut PassContext<'_>) -> u64 {
        let key = (
            cx.plan.frame.instances_generation,
            std::sync::Arc::as_ptr(&cx.plan.frame.instances) as usize,
            cx.scene.bindings_version,
        );
        if self.casters_key == Some(key) {
            return 0;
        }
        let instances = &cx.plan.frame.instances;
        let kind = |i: usize| {
            let m = instances[i]
                .material
                .0
                .min(cx.scene.material_count.saturating_sub(1));
            cx.scene.material_kinds.get(m as usize).map(|k| (m, k))
        };
        let masked_material = |i: usize| kind(i).and_then(|(m, k)| k.masked.then_some(m));
        // Blended instances cast no shadow (the reference's shadow rays pass them).
        let blended = |i: usize| kind(i).is_some_and(|(_, k)| k.blended);
        let mut order: Vec<usize> = (0..instances.len())
            .filter(|&i| (instances[i].mesh.0 as usize) < cx.scene.meshes.len())
            .filter(|&i| !blended(i))
            .collect();
        order.sort_by_key(|&i| (masked_material(i), instances[i].mesh.0, i));
        self.caster_draws.clear();
        self.slot_of = vec![u32::MAX; instances.len()];
        self.slot_bounds.clear();
        let mut data: Vec<[[f32; 4]; 4]> = Vec::with_capacity(order.len().max(1));
        for (slot, &i) in order.iter().enumerate() {
            let inst = &instances[i];
            let masked = masked_material(i);
            data.push(inst.world.to_cols_array_2d());
            let scale = crate::math::max_axis_scale(&inst.world);
            self.slot_bounds
                .push((inst.bounds.min, inst.bounds.max, scale));
            self.slot_of[i] = slot as u32;
            match self.caster_draws.last_mut() {
                Some(d) if d.0 == inst.mesh.0 && d.3 == masked => d.2 += 1,
                _ => self
                    .caster_draws
                    .push((inst.mesh.0, slot as u32, 1, masked)),
            }
        }
        if data.is_empty() {
            data.push([[0.0; 4]; 4]);
        }
        if self
            .casters
            .write(cx.device, cx.queue, bytemuck::cast_slice(&data))
        {
            self.group = None;
        }
        self.casters_key = Some(key);
        (data.len() * 64) as u64
    }
}

/// The coarsest level of a mesh with per-level object-space `errors` whose error, drawn
/// at each caster's scale into a `resolution`² map seen through `clip_from_world`, stays
/// within `threshold` texels at the caster's nearest corner (level 0 where a caster
/// reaches the light's plane).
pub fn caster_level(
    errors: &[f32],
    casters: impl Iterator<Item = (glam::Vec3, glam::Vec3, f32)>,
    clip_from_world: &glam::Mat4,
    resolution: u32,
    threshold: f32,
) -> usize {
    if errors.len() <= 1 || !(threshold > 0.0) {
        return 0;
    }
    // Texels per world unit at clip w = 1 (perspective: divide by w; orthographic:
    // w is 1 everywhere).
    let m = clip_from_world;
    let per_unit = 0.5
        * resolution as f32
        * m.row(0)
            .truncate()
            .length()
            .max(m.row(1).truncate().length());
    let row_w = m.row(3);
    let mut worst = 0.0f32;
    for (min, max, scale) in casters {
        let w = crate::math::Aabb { min, max }
            .corners()
            .iter()
            .map(|p| row_w.dot(p.extend(1.0)))
            .fold(f32::INFINITY, f32::min);
        if !(w > 1e-3) {
            return 0;
        }
        worst = worst.max(scale * per_unit / w);
    }
    (0..errors.len())
        .rev()
        .find(|&k| errors[k] * worst <= threshold)
        .unwrap_or(0)
}

impl ShadowPass {
    /// The alpha-tested caster pipeline and the material groups it binds.
    fn prepare_masked(&mut self, device: &wgpu::Device, scene: &SceneGpu) {
        let (_, material_layout) = self.masked.get_or_insert_with(|| {
            let variant = ShaderVariant::new(VARIANT.path, &["ALPHA_MASK"]);
            let material_layout = super::gbuffer::material_layout(device);
            let module = create_module(device, &variant);
            let pl =
                super::pipeline_layout(device, VARIANT.path, &[&self.layout, &material_layout]);
            let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("shadows/depth.wgsl[ALPHA_MASK]"),
                layout: Some(&pl),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some("vs_masked"),
                    compilation_options: Default::default(),
                    buffers: &[Some(wgpu::VertexBufferLayout {
                        array_stride: VERTEX_STRIDE,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        // position at 0, uv at 24 (after the normal)
                        attributes: &[
                            wgpu::VertexAttribute {
                                format: wgpu::VertexFormat::Float32x3,
                                offset: 0,
                                shader_location: 0,
                            },
                            wgpu::VertexAttribute {
                                format: wgpu::VertexFormat::Float32x2,
                                offset: 24,
                                shader_location: 2,
                            },
                        ],
                    })],
                },
                primitive: wgpu::PrimitiveState::default(),
                depth_stencil: Some(caster_depth()),
                multisample: wgpu::MultisampleState::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some("fs_masked"),
                    compilation_options: Default::default(),
                    targets: &[],
                }),
                multiview_mask: None,
                cache: None,
            });
            (pipeline, material_layout)
        });
        if self.material_groups.as_ref().map(|g| g.0) != Some(scene.bindings_version) {
            let sampler = super::gbuffer::base_color_sampler(device);
            let groups = super::gbuffer::material_groups(device, material_layout, &sampler, scene);
            self.material_groups = Some((scene.bindings_version, groups));
        }
    }
}

impl Pass for ShadowPass {
    fn name(&self) -> &'static str {
        "shadows"
    }

    fn declare(&self, plan: &FramePlan<'_>) -> PassDecl {
        let shadows = plan.shadows;
        PassDecl::new()
            .writes([Resource::SHADOW_MAPS])
            .skip_if(plan.lit_skip())
            .skip_if((!shadows.any_requested).then(|| "no light casts shadows".to_string()))
            .skip_if(
                (!shadows.samples())
                    .then(|| "no shadow-casting light needs a map (see shadow_maps)".to_string()),
            )
    }

    fn record(&mut self, cx: &mut PassContext<'_>) {
        self.triangles = (0, 0);
        let (maps, bytes, static_drawn) = self.run(cx);
        (
            cx.stats.shadow_atlas.triangles,
            cx.stats.shadow_atlas.triangles_full,
        ) = self.triangles;
        cx.stats.upload_bytes += bytes;
        cx.stats.shadow_atlas.rendered = maps
            .iter()
            .filter(|m| m.state == ShadowMapState::Rendered)
            .count() as u32;
        cx.stats.shadow_atlas.reused = maps
            .iter()
            .filter(|m| m.state == ShadowMapState::Reused)
            .count() as u32;
        cx.stats.shadow_atlas.restored = maps
            .iter()
            .filter(|m| m.state == ShadowMapState::Restored)
            .count() as u32;
        cx.stats.shadow_atlas.static_drawn = static_drawn;
        cx.stats.shadow_maps = maps;
    }
}
