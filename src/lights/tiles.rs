//! Loose tiles over the objects, each with the sorted list of lights that may reach its
//! objects.
//!
//! Each object belongs to one tile: the tile of its centre, on the level whose tile size
//! (`tile · 2^k`) is the first at least as large as the object's largest extent. A level's
//! objects may stick out of their tiles by up to `reach` (the level's largest half-extent
//! per axis), so a light is listed in every tile that can hold the centre of a box it
//! touches: within its radius plus `reach`, rows of tiles cut to the sphere's width. Then
//! every light that touches an object is in its tile's list. Lights are binned in index
//! order, so every list is ascending, and the lights' test spheres are copied alongside
//! for testing four (SSE2) or eight (AVX2) at a time.
//!
//! Boxes centred outside the core (where most centres are) get levels of their own, so a
//! few far-away boxes do not stretch the core's tiles. Boxes that are empty belong to no
//! tile (no light reaches them); boxes with non-finite coordinates, too large for the top
//! level, or absurdly far out are `LOOSE` and tested against every light.

use super::shape::LightShape;
use crate::math::Aabb;
use glam::Vec3;
use std::sync::atomic::{AtomicBool, Ordering};

/// Levels `0..=MAX_LEVEL`, tile sizes `tile · 2^k`; each twice, for the core and for
/// boxes outside it.
const MAX_LEVEL: usize = 24;
const LEVELS: usize = MAX_LEVEL + 1;
/// Lights tested per step (SSE2); the light arrays are padded by [`PAD`].
pub(crate) const LANES: usize = 4;
/// Padding after the light arrays: enough for the widest step (AVX2, 8 lanes).
const PAD: usize = 8;
/// Boxes centred farther out than this on some axis are loose.
const FAR: f32 = 1e15;
/// The tile of an empty box: no light reaches it.
pub(crate) const EMPTY: u32 = u32::MAX;
/// The tile of a box tested against every light.
pub(crate) const LOOSE: u32 = u32::MAX - 1;

#[derive(Clone, Debug, Default)]
struct Level {
    members: usize,
    center_min: Vec3,
    center_max: Vec3,
    /// Largest half-extent of the level's boxes, per axis.
    reach: Vec3,
    origin: Vec3,
    size: Vec3,
    inv_size: Vec3,
    dims: [usize; 3],
    /// First tile of this level in the tile numbering.
    base: usize,
}

impl Level {
    /// Tile coordinate of `x` along `axis`, unclamped: `floor` of the scaled offset,
    /// non-decreasing in `x`. Box centres and light ranges go through this same
    /// arithmetic, so monotonicity alone puts every centre inside the ranges that must
    /// hold it.
    ///
    /// This returns the scaled offset before `floor`: callers compare it with 0 and
    /// `dims + 1` (`floor(f) < 0` exactly when `f < 0`, `floor(f) > dims` exactly when
    /// `f >= dims + 1`) and truncate it once clamped to `[0, dims - 1]`, where truncation
    /// is `floor` (and `f32::floor` is a libm call on baseline x86-64).
    #[inline(always)]
    fn coord(&self, x: f32, axis: usize) -> f32 {
        (x - self.origin[axis]) * self.inv_size[axis]
    }

    /// `floor(f)` clamped to the grid along `axis` (NaN gives 0).
    #[inline(always)]
    fn clamp(&self, f: f32, axis: usize) -> usize {
        // Through `i32`, whose conversion is one instruction plus a cheap overflow check
        // (`dims` is far below 2^31).
        f.max(0.0).min((self.dims[axis] - 1) as f32) as i32 as usize
    }

    /// The tile of `center`, or `None` outside the level's grid. A centre can land one
    /// past the last tile through rounding; it is clamped into it.
    fn tile_of(&self, center: Vec3) -> Option<usize> {
        let mut t = [0; 3];
        for (axis, t) in t.iter_mut().enumerate() {
            let f = self.coord(center[axis], axis);
            // `floor(f)` in `[0, dims]`; NaN fails.
            if !(f >= 0.0 && f < (self.dims[axis] + 1) as f32) {
                return None;
            }
            *t = self.clamp(f, axis);
        }
        Some(self.base + (t[2] * self.dims[1] + t[1]) * self.dims[0] + t[0])
    }

    /// The tiles (as coordinate ranges) whose objects a sphere may touch, or `None`.
    fn range(&self, center: Vec3, radius: f32) -> Option<[(usize, usize); 3]> {
        // Rounding slack, far above the few ulps the tile arithmetic can be off by.
        let pad = 1e-5 * (center.abs() + self.origin.abs() + self.reach + self.size + radius);
        let grow = self.reach + pad + radius;
        let mut r = [(0, 0); 3];
        for (axis, r) in r.iter_mut().enumerate() {
            let lo = self.coord(center[axis] - grow[axis], axis);
            let hi = self.coord(center[axis] + grow[axis], axis);
            // Centres `floor` into [0, dims] (see `tile_of`).
            if hi < 0.0 || lo >= (self.dims[axis] + 1) as f32 {
                return None;
            }
            *r = (self.clamp(lo, axis), self.clamp(hi, axis));
        }
        Some(r)
    }

    /// Distance from `p` to the slab of tiles `i` along `axis`; the outermost slabs reach
    /// to infinity, since centres past the grid's ends are clamped into them.
    #[inline(always)]
    fn slab_gap(&self, p: f32, axis: usize, i: usize) -> f32 {
        let o = self.origin[axis];
        let lo = if i == 0 {
            f32::NEG_INFINITY
        } else {
            o + i as f32 * self.size[axis]
        };
        let hi = if i + 1 == self.dims[axis] {
            f32::INFINITY
        } else {
            o + (i + 1) as f32 * self.size[axis]
        };
        (lo - p).max(p - hi).max(0.0)
    }

    /// Calls `f(first, last)` for each row of tiles (a run along x, inclusive) whose
    /// boxes a sphere may touch. Rows away from the centre are cut to the width of the
    /// sphere at the row's nearest point: a box touching the sphere has its centre in a
    /// slab `gy`, `gz` away (less `reach`) and so within `sqrt(r² - gy² - gz²) + reach`
    /// of the centre along x.
    fn rows(&self, center: Vec3, radius: f32, mut f: impl FnMut(usize, usize)) {
        let Some([(x0, x1), (y0, y1), (z0, z1)]) = self.range(center, radius) else {
            return;
        };
        let pad = 1e-5 * (center.abs() + self.origin.abs() + self.reach + self.size + radius);
        let reach = self.reach + pad;
        let r = radius + pad.max_element();
        let r2 = r * r;
        let d = self.dims;
        for z in z0..=z1 {
            let gz = (self.slab_gap(center.z, 2, z) - reach.z).max(0.0);
            let rz = r2 - gz * gz;
            if rz < 0.0 {
                continue;
            }
            for y in y0..=y1 {
                let gy = (self.slab_gap(center.y, 1, y) - reach.y).max(0.0);
                let ryz = rz - gy * gy;
                if ryz < 0.0 {
                    continue;
                }
                let (mut a, mut b) = (x0, x1);
                if ryz < r2 {
                    let half = ryz.sqrt() + reach.x;
                    let lo = self.coord(center.x - half, 0);
                    let hi = self.coord(center.x + half, 0);
                    if hi < 0.0 || lo >= (d[0] + 1) as f32 {
                        continue;
                    }
                    (a, b) = (self.clamp(lo, 0), self.clamp(hi, 0));
                }
                let row = self.base + (z * d[1] + y) * d[0];
                f(row + a, row + b);
            }
        }
    }
}

/// The smallest `k` with `ratio <= 2^k` (0 for `ratio <= 1`), read off the float's
/// exponent; `usize::MAX` for infinite or NaN ratios.
fn level_of(ratio: f32) -> usize {
    if ratio <= 1.0 {
        return 0;
    }
    if !ratio.is_finite() {
        return usize::MAX;
    }
    let bits = ratio.to_bits();
    let exp = ((bits >> 23) & 0xff) as usize - 127;
    exp + ((bits & 0x7f_ffff) != 0) as usize
}

/// Tile geometry: which tile each object is in.
#[derive(Clone, Debug, Default)]
pub(crate) struct Tiles {
    /// Core levels `0..LEVELS`, then levels for boxes outside the core.
    levels: Vec<Level>,
    /// Levels with members, ascending.
    active: Vec<usize>,
    count: usize,
    samples: Vec<f32>,
}

/// Where most box centres are: per axis, the 5th to 95th percentile of up to ~256
/// sampled centres, widened on both sides by that span (so a uniform spread is all core).
/// Empty when there are no ordinary boxes.
fn core_box(boxes: &[Aabb], samples: &mut Vec<f32>) -> Aabb {
    let stride = (boxes.len() / 256).max(1);
    let mut core = Aabb::EMPTY;
    for axis in 0..3 {
        samples.clear();
        samples.extend(
            boxes
                .iter()
                .step_by(stride)
                .filter(|b| !b.is_empty() && b.min.is_finite() && b.max.is_finite())
                .map(|b| b.center()[axis])
                .filter(|c| c.abs() <= FAR),
        );
        if samples.is_empty() {
            return Aabb::EMPTY;
        }
        let last = samples.len() - 1;
        let lo = *samples.select_nth_unstable_by(last / 20, f32::total_cmp).1;
        let hi = *samples
            .select_nth_unstable_by(last - last / 20, f32::total_cmp)
            .1;
        let span = hi - lo;
        core.min[axis] = lo - span;
        core.max[axis] = hi + span;
    }
    core
}

/// Per-tile light lists, with each entry's test sphere.
#[derive(Clone, Debug, Default)]
pub(crate) struct TileLists {
    start: Vec<u32>,
    cx: Vec<f32>,
    cy: Vec<f32>,
    cz: Vec<f32>,
    r2: Vec<f32>,
    light: Vec<u32>,
    /// Tiles listing a spot light, which needs the cone test.
    cones: Vec<bool>,
    cursor: Vec<u32>,
    spans: Vec<Span>,
    cone_marks: Vec<i32>,
    /// Every light's test sphere, `[x, y, z, r²]`.
    spheres: Vec<[f32; 4]>,
    /// Whether to filter with AVX2 (see [`force_baseline_simd`]).
    avx2: bool,
}

static BASELINE_ONLY: AtomicBool = AtomicBool::new(false);

/// Makes lists binned from now on filter with the baseline SSE2 code even where AVX2 is
/// available (both give the same lists; this is for testing the baseline path).
#[doc(hidden)]
pub fn force_baseline_simd(on: bool) {
    BASELINE_ONLY.store(on, Ordering::Relaxed);
}

fn use_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        !BASELINE_ONLY.load(Ordering::Relaxed)
            && std::is_x86_feature_detected!("avx2")
            && std::is_x86_feature_detected!("popcnt")
    }
    #[cfg(not(target_arch = "x86_64"))]
    false
}

impl Tiles {
    /// Number of tiles, all levels together.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Lays tiles of level-0 size `tile` over `boxes` and writes each box's tile (or
    /// [`EMPTY`] or [`LOOSE`]) into `tile_of`.
    pub fn layout(&mut self, boxes: &[Aabb], tile: f32, tile_of: &mut Vec<u32>) {
        if self.levels.len() != 2 * LEVELS {
            self.levels = vec![Level::default(); 2 * LEVELS];
        }
        for level in &mut self.levels {
            level.members = 0;
            level.center_min = Vec3::INFINITY;
            level.center_max = Vec3::NEG_INFINITY;
            level.reach = Vec3::ZERO;
        }
        tile_of.clear();
        let inv_tile = 1.0 / tile;
        let core = core_box(boxes, &mut self.samples);
        // Classify, keeping the level in `tile_of` for now. Boxes centred outside the
        // core go to levels of their own, so that a few outliers do not stretch the
        // core's tiles.
        for b in boxes {
            let class = if b.is_empty() {
                EMPTY
            } else {
                let size = b.max - b.min;
                let center = b.center();
                let k = level_of(size.max_element() * inv_tile);
                let finite = b.min.is_finite() && b.max.is_finite();
                if !finite || k > MAX_LEVEL || center.abs().max_element() > FAR {
                    LOOSE
                } else {
                    let far = !(center.cmpge(core.min).all() && center.cmple(core.max).all());
                    let k = k + far as usize * LEVELS;
                    let level = &mut self.levels[k];
                    level.members += 1;
                    level.center_min = level.center_min.min(center);
                    level.center_max = level.center_max.max(center);
                    level.reach = level.reach.max(0.5 * size);
                    k as u32
                }
            };
            tile_of.push(class);
        }
        // Size each level's grid over its centres, with at most a few tiles per member.
        self.active.clear();
        self.count = 0;
        for (k, level) in self.levels.iter_mut().enumerate() {
            if level.members == 0 {
                continue;
            }
            self.active.push(k);
            let span = level.center_max - level.center_min;
            let cap = (4 * level.members + 1024) as f64;
            let mut size = tile * (1u64 << (k % LEVELS)) as f32;
            let dims = loop {
                let d = (span / size).floor() + 1.0;
                if (d.x as f64) * (d.y as f64) * (d.z as f64) <= cap {
                    break [d.x as usize, d.y as usize, d.z as usize];
                }
                size *= 1.25;
            };
            level.origin = level.center_min;
            level.size = Vec3::splat(size);
            level.inv_size = 1.0 / level.size;
            level.dims = dims;
            level.base = self.count;
            self.count += dims[0] * dims[1] * dims[2];
        }
        for (class, b) in tile_of.iter_mut().zip(boxes) {
            if *class < LOOSE {
                let tile = self.levels[*class as usize].tile_of(b.center());
                *class = tile.expect("a member's centre is inside its level") as u32;
            }
        }
    }

    /// The tile a box (say, one that moved) belongs to in the current layout: [`EMPTY`]
    /// for an empty box, `None` if it fits no level (outside its grid or wider than its
    /// reach).
    pub fn place(&self, b: &Aabb) -> Option<u32> {
        if b.is_empty() {
            return Some(EMPTY);
        }
        if !(b.min.is_finite() && b.max.is_finite()) {
            return None;
        }
        let half = 0.5 * (b.max - b.min);
        let center = b.center();
        self.active
            .iter()
            .map(|&k| &self.levels[k])
            .filter(|level| half.cmple(level.reach).all())
            .find_map(|level| level.tile_of(center))
            .map(|t| t as u32)
    }

    /// Calls `f(first, last)` for every run of tiles (inclusive) whose boxes `shape` may
    /// touch (a local light).
    pub fn for_each_run(&self, shape: &LightShape, mut f: impl FnMut(usize, usize)) {
        let Some((center, radius)) = shape.bounding_sphere() else {
            return;
        };
        for &k in &self.active {
            self.levels[k].rows(center, radius, &mut f);
        }
    }

    /// Bins the local lights among `selected` (ascending indices into `shapes`) into
    /// per-tile lists, which come out ascending.
    pub fn bin(
        &self,
        shapes: &[LightShape],
        selected: impl Iterator<Item = u32>,
        lists: &mut TileLists,
    ) {
        let tiles = self.count;
        lists.avx2 = use_avx2();
        // Each light's runs of tiles, once; then the tiles' counts from +1/-1 marks at the
        // ends of each run (and the same for spot lights, which make a tile need the cone
        // test).
        lists.spans.clear();
        for l in selected {
            let shape = &shapes[l as usize];
            if shape.is_local() {
                let spans = &mut lists.spans;
                self.for_each_run(shape, |first, last| {
                    spans.push(Span {
                        light: l,
                        first: first as u32,
                        last: last as u32,
                    })
                });
            }
        }
        lists.start.clear();
        lists.start.resize(tiles + 1, 0);
        lists.cone_marks.clear();
        lists.cone_marks.resize(tiles + 1, 0);
        for span in &lists.spans {
            let cone = shapes[span.light as usize].is_cone() as i32;
            let (first, last) = (span.first as usize, span.last as usize);
            // Marks at `start[t + 1]`, so that the prefix sums below leave each tile's
            // count there.
            lists.start[first + 1] = lists.start[first + 1].wrapping_add(1);
            if last + 2 <= tiles {
                lists.start[last + 2] = lists.start[last + 2].wrapping_sub(1);
            }
            lists.cone_marks[first] += cone;
            lists.cone_marks[last + 1] -= cone;
        }
        lists.cones.clear();
        let (mut count, mut cones, mut total) = (0u32, 0i32, 0u32);
        for t in 0..tiles {
            count = count.wrapping_add(lists.start[t + 1]);
            cones += lists.cone_marks[t];
            lists.cones.push(cones > 0);
            lists.start[t] = total;
            total += count;
        }
        lists.start[tiles] = total;
        let n = total as usize;
        lists.cursor.clear();
        lists.cursor.extend_from_slice(&lists.start[..tiles]);
        lists.light.clear();
        lists.light.resize(n + PAD, u32::MAX);
        // Scattered stores of the light index only, then the spheres in entry order.
        let (cursor, light) = (&mut lists.cursor[..], &mut lists.light[..]);
        for span in &lists.spans {
            for t in &mut cursor[span.first as usize..=span.last as usize] {
                light[*t as usize] = span.light;
                *t += 1;
            }
        }
        lists.spheres.clear();
        lists.spheres.extend(shapes.iter().map(|s| {
            let (c, _) = s.bounding_sphere().unwrap_or_default();
            [c.x, c.y, c.z, s.radius2()]
        }));
        // Padding is never within reach (and is masked off anyway).
        for v in [&mut lists.cx, &mut lists.cy, &mut lists.cz, &mut lists.r2] {
            v.clear();
            v.resize(n + PAD, f32::INFINITY);
        }
        let spheres = &lists.spheres;
        let entries = lists.cx.iter_mut().zip(&mut lists.cy).zip(&mut lists.cz);
        for (((x, y), z), (r2, &l)) in entries.zip(lists.r2.iter_mut().zip(&lists.light[..n])) {
            [*x, *y, *z, *r2] = spheres[l as usize];
        }
    }
}

/// A run of tiles `first..=last` a light is binned into.
#[derive(Clone, Copy, Debug)]
struct Span {
    light: u32,
    first: u32,
    last: u32,
}

impl TileLists {
    /// No entries, in `tiles` tiles.
    pub fn clear(&mut self, tiles: usize) {
        self.start.clear();
        self.start.resize(tiles + 1, 0);
        self.cones.clear();
        self.cones.resize(tiles, false);
    }

    /// Number of light entries in tile `t`.
    pub fn len_of(&self, t: usize) -> usize {
        (self.start[t + 1] - self.start[t]) as usize
    }

    /// Entries in all tiles.
    pub fn entries(&self) -> usize {
        self.start.last().map_or(0, |&n| n as usize)
    }

    /// Appends to `out`, ascending, the lights of tile `t` that touch `b` (by
    /// [`LightShape::touches`], for the shapes the lists were binned from); returns how
    /// many entries it tested.
    pub fn filter(&self, t: usize, b: &Aabb, shapes: &[LightShape], out: &mut Vec<u32>) -> usize {
        let (start, end) = (self.start[t] as usize, self.start[t + 1] as usize);
        if start == end {
            return 0;
        }
        #[cfg(target_arch = "x86_64")]
        if !self.cones[t] && self.avx2 {
            // SAFETY: `avx2` is only set where the CPU has AVX2 and POPCNT.
            unsafe { avx2::filter_spheres(self, start, end, b, out) };
            return end - start;
        }
        let test = BoxTest::new(b);
        if self.cones[t] {
            let mut i = start;
            while i < end {
                let mut mask = test.mask(self, i);
                if end - i < LANES {
                    mask &= (1u32 << (end - i)) - 1;
                }
                while mask != 0 {
                    let j = i + mask.trailing_zeros() as usize;
                    mask &= mask - 1;
                    let l = self.light[j];
                    // A light missing from `shapes` is stale (see the builder), and the
                    // caller drops it.
                    let shape = shapes.get(l as usize);
                    if shape.is_none_or(|s| !s.is_cone() || s.cone_rest(b)) {
                        out.push(l);
                    }
                }
                i += LANES;
            }
        } else {
            // Branch-free: every lane's light is written at the end, only hits advance it.
            out.reserve(end - start + LANES);
            let spare = out.spare_capacity_mut();
            let mut n = 0;
            let mut i = start;
            while i < end {
                let mut mask = test.mask(self, i);
                if end - i < LANES {
                    mask &= (1u32 << (end - i)) - 1;
                }
                for k in 0..LANES {
                    spare[n].write(self.light[i + k]);
                    n += (mask >> k & 1) as usize;
                }
                i += LANES;
            }
            let len = out.len() + n;
            // SAFETY: `reserve` made room for `end - start + LANES` more entries, and each
            // of the first `n` spare slots was written before `n` moved past it.
            unsafe { out.set_len(len) };
        }
        end - start
    }
}

/// A box ready for testing [`LANES`] light spheres at once.
struct BoxTest {
    #[cfg(target_arch = "x86_64")]
    v: [std::arch::x86_64::__m128; 6],
    #[cfg(not(target_arch = "x86_64"))]
    b: Aabb,
}

impl BoxTest {
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn new(b: &Aabb) -> BoxTest {
        use std::arch::x86_64::_mm_set1_ps;
        let f = [b.min.x, b.min.y, b.min.z, b.max.x, b.max.y, b.max.z];
        // SAFETY: SSE2 is part of the x86-64 baseline.
        BoxTest {
            v: f.map(|x| unsafe { _mm_set1_ps(x) }),
        }
    }

    #[cfg(not(target_arch = "x86_64"))]
    fn new(b: &Aabb) -> BoxTest {
        BoxTest { b: *b }
    }

    /// Bit `k` set when entry `i + k`'s sphere reaches the box: the arithmetic of
    /// [`box_distance2`](super::shape::box_distance2), in the same order, so that the
    /// result is bit for bit that of [`LightShape::touches`]'s sphere test.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn mask(&self, lists: &TileLists, i: usize) -> u32 {
        use std::arch::x86_64::*;
        let n = lists.light.len();
        assert!(i + LANES <= n);
        debug_assert!(
            [&lists.cx, &lists.cy, &lists.cz, &lists.r2]
                .iter()
                .all(|a| a.len() == n)
        );
        let [min_x, min_y, min_z, max_x, max_y, max_z] = self.v;
        // SAFETY: every array holds `n >= i + LANES` floats (asserted above), and SSE2
        // is part of the x86-64 baseline.
        unsafe {
            let load = |a: &Vec<f32>| _mm_loadu_ps(a.as_ptr().add(i));
            let zero = _mm_setzero_ps();
            // gap = max(max(lo - p, p - hi), 0), as `axis_gap` computes it: `maxps`
            // returns its second operand when either is NaN, like `fmax`.
            let gap = |lo: __m128, hi: __m128, p: __m128| {
                _mm_max_ps(_mm_max_ps(_mm_sub_ps(lo, p), _mm_sub_ps(p, hi)), zero)
            };
            let gx = gap(min_x, max_x, load(&lists.cx));
            let gy = gap(min_y, max_y, load(&lists.cy));
            let gz = gap(min_z, max_z, load(&lists.cz));
            let d2 = _mm_add_ps(
                _mm_add_ps(_mm_mul_ps(gx, gx), _mm_mul_ps(gy, gy)),
                _mm_mul_ps(gz, gz),
            );
            _mm_movemask_ps(_mm_cmple_ps(d2, load(&lists.r2))) as u32
        }
    }

    /// Portable fallback of the above.
    #[cfg(not(target_arch = "x86_64"))]
    #[inline(always)]
    fn mask(&self, lists: &TileLists, i: usize) -> u32 {
        use super::shape::box_distance2;
        let mut mask = 0;
        for k in 0..LANES {
            let j = i + k;
            let c = Vec3::new(lists.cx[j], lists.cy[j], lists.cz[j]);
            mask |= ((box_distance2(self.b.min, self.b.max, c) <= lists.r2[j]) as u32) << k;
        }
        mask
    }
}

/// The sphere test eight lights at a time, with the hits packed by one permute and
/// stored at once, for CPUs with AVX2.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{PAD, TileLists};
    use crate::math::Aabb;
    use std::arch::x86_64::*;

    /// For each 8-bit mask, the lanes of its set bits, packed to the front.
    static COMPRESS: [[u32; 8]; 256] = {
        let mut table = [[0; 8]; 256];
        let mut mask = 0;
        while mask < 256 {
            let (mut k, mut lane) = (0, 0);
            while lane < 8 {
                if mask >> lane & 1 == 1 {
                    table[mask][k] = lane as u32;
                    k += 1;
                }
                lane += 1;
            }
            mask += 1;
        }
        table
    };

    /// Appends to `out`, ascending, the lights among entries `start..end` whose sphere
    /// reaches `b`: the arithmetic of `box_distance2`, in the same order, so that the
    /// result is bit for bit that of the SSE2 path and of `LightShape::touches`'s sphere
    /// test (`maxps` returns its second operand on NaN in both widths, like `fmax`).
    ///
    /// # Safety
    ///
    /// The CPU must have AVX2 and POPCNT.
    #[target_feature(enable = "avx2,popcnt")]
    pub unsafe fn filter_spheres(
        lists: &TileLists,
        start: usize,
        end: usize,
        b: &Aabb,
        out: &mut Vec<u32>,
    ) {
        let n = lists.light.len();
        assert!(start <= end && end + PAD <= n);
        assert!(
            [&lists.cx, &lists.cy, &lists.cz, &lists.r2]
                .iter()
                .all(|a| a.len() == n)
        );
        out.reserve(end - start + 8);
        let base = out.len();
        let (min_x, min_y, min_z) = (
            _mm256_set1_ps(b.min.x),
            _mm256_set1_ps(b.min.y),
            _mm256_set1_ps(b.min.z),
        );
        let (max_x, max_y, max_z) = (
            _mm256_set1_ps(b.max.x),
            _mm256_set1_ps(b.max.y),
            _mm256_set1_ps(b.max.z),
        );
        let zero = _mm256_setzero_ps();
        let gap = |lo: __m256, hi: __m256, p: __m256| {
            _mm256_max_ps(
                _mm256_max_ps(_mm256_sub_ps(lo, p), _mm256_sub_ps(p, hi)),
                zero,
            )
        };
        let mut hits = 0;
        let mut i = start;
        // SAFETY: loads read `i..i + 8` with `i < end`, inside the `PAD` entries past
        // `end` (asserted above); each store writes 8 ids at `base + hits` with
        // `hits <= i - start`, inside the room reserved above; the first `hits` of them
        // are the ones kept.
        unsafe {
            let dst = out.as_mut_ptr().add(base);
            while i < end {
                let load = |a: &Vec<f32>| _mm256_loadu_ps(a.as_ptr().add(i));
                let gx = gap(min_x, max_x, load(&lists.cx));
                let gy = gap(min_y, max_y, load(&lists.cy));
                let gz = gap(min_z, max_z, load(&lists.cz));
                let d2 = _mm256_add_ps(
                    _mm256_add_ps(_mm256_mul_ps(gx, gx), _mm256_mul_ps(gy, gy)),
                    _mm256_mul_ps(gz, gz),
                );
                let within = _mm256_cmp_ps::<_CMP_LE_OQ>(d2, load(&lists.r2));
                let mut mask = _mm256_movemask_ps(within) as u32;
                if end - i < 8 {
                    mask &= (1u32 << (end - i)) - 1;
                }
                let ids = _mm256_loadu_si256(lists.light.as_ptr().add(i).cast());
                let lanes = _mm256_loadu_si256(COMPRESS[mask as usize].as_ptr().cast());
                let packed = _mm256_permutevar8x32_epi32(ids, lanes);
                _mm256_storeu_si256(dst.add(hits).cast(), packed);
                hits += mask.count_ones() as usize;
                i += 8;
            }
            out.set_len(base + hits);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_from_exponents() {
        assert_eq!(level_of(0.0), 0);
        assert_eq!(level_of(1.0), 0);
        assert_eq!(level_of(1.0001), 1);
        assert_eq!(level_of(2.0), 1);
        assert_eq!(level_of(2.5), 2);
        assert_eq!(level_of(4.0), 2);
        assert_eq!(level_of(1000.0), 10);
        assert_eq!(level_of(f32::INFINITY), usize::MAX);
        assert_eq!(level_of(f32::NAN), usize::MAX);
    }
}
