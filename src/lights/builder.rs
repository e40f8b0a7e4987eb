//! [`LightListBuilder`]: full rebuilds and exact incremental updates of the lists.

use super::ObjectLightLists;
use super::shape::LightShape;
use super::tiles::{EMPTY, LOOSE, TileLists, Tiles};
use crate::frame::LightData;
use crate::math::Aabb;
use std::sync::Arc;

/// What the last [`rebuild`](LightListBuilder::rebuild) or
/// [`update`](LightListBuilder::update) did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LightListStats {
    /// Whether everything was rebuilt (a rebuild, or an update with so many changes that
    /// rebuilding was cheaper).
    pub full_rebuild: bool,
    /// Objects whose lists were recomputed or patched: every object on a rebuild, none
    /// when nothing changed.
    pub lists_rewritten: usize,
    /// Objects whose bounds changed or that were added (updates only).
    pub moved_objects: usize,
    /// Lights whose volume changed or that were added or removed (updates only).
    pub changed_lights: usize,
    /// Light entries in the tiles' lists, and how many of them were tested against boxes.
    pub tile_entries: usize,
    pub entries_tested: usize,
    /// List entries after the call.
    pub entries: usize,
}

/// One bit per index.
#[derive(Clone, Debug, Default)]
struct BitSet(Vec<u64>);

impl BitSet {
    fn reset(&mut self, n: usize) {
        self.0.clear();
        self.0.resize(n.div_ceil(64), 0);
    }

    #[inline]
    fn get(&self, i: usize) -> bool {
        self.0[i / 64] >> (i % 64) & 1 != 0
    }

    #[inline]
    fn set(&mut self, i: usize) {
        self.0[i / 64] |= 1 << (i % 64);
    }

    /// Room for `n` bits, keeping those set.
    fn grow(&mut self, n: usize) {
        if self.0.len() < n.div_ceil(64) {
            self.0.resize(n.div_ceil(64), 0);
        }
    }

    /// The set bits below `n`, ascending.
    fn ones_below(&self, n: usize) -> impl Iterator<Item = u32> + '_ {
        self.0.iter().enumerate().flat_map(move |(w, &word)| {
            let mut bits = word;
            std::iter::from_fn(move || {
                (bits != 0).then(|| {
                    let b = bits.trailing_zeros() as usize;
                    bits &= bits - 1;
                    w * 64 + b
                })
            })
            .take_while(move |&i| i < n)
            .map(|i| i as u32)
        })
    }
}

/// Builds [`ObjectLightLists`] for boxes and lights, and keeps them up to date.
///
/// [`rebuild`](Self::rebuild) lays loose tiles over the boxes (level-0 tiles about the
/// median light radius, or the size of most boxes if larger; larger boxes go to levels
/// with tiles twice, four times … as large), bins every light into the tiles whose boxes
/// it may reach — in light order, so every tile's list is ascending — and tests each box
/// against its tile's list only, writing the lists in object order.
///
/// [`update`](Self::update) is told which objects and lights may have moved. It compares
/// those with the copies it keeps (so listing an unchanged one costs a comparison) and
/// keeps the tiles. Changed lights are marked stale in the full binning and binned apart
/// where they are now (everything is binned again once a quarter of the lights are
/// stale). Moved objects get new lists; objects in tiles that a changed light reached
/// before or reaches now drop the changed lights and merge in those that reach them now;
/// every other list is copied. Objects that moved out of every tile are tested against
/// every light until enough of them make a rebuild worthwhile. The result equals a
/// rebuild exactly, because every decision is made by the same predicate on the same
/// values.
///
/// Scratch buffers and both list buffers are reused, so a steady stream of updates does
/// not allocate — provided nobody still holds the [`shared`](Self::shared) lists from two
/// calls back (those are written in place once released).
#[derive(Clone, Debug)]
pub struct LightListBuilder {
    tile_size: Option<f32>,
    rebuild_fraction: f32,
    /// Level-0 tile size of the current layout.
    tile: f32,
    built: bool,
    boxes: Vec<Aabb>,
    shapes: Vec<LightShape>,
    /// Each box's tile, [`EMPTY`] or [`LOOSE`].
    tile_of: Vec<u32>,
    tiles: Tiles,
    /// Every light, binned where it was at the last full binning.
    lists: TileLists,
    /// Lights changed since then, whose entries in `lists` are out of date.
    stale: BitSet,
    stale_count: usize,
    /// The stale lights that still exist, binned where they are now.
    fresh: TileLists,
    /// Lights tested against every box: those that are neither local nor reach nothing.
    globals: Vec<u32>,
    /// Moved boxes that fit no tile (and are tested against every light meanwhile)
    /// since the last rebuild.
    overflow: usize,
    current: Arc<ObjectLightLists>,
    spare: Arc<ObjectLightLists>,
    generation: u64,
    stats: LightListStats,
    // Update scratch.
    changed_lists: TileLists,
    changed_globals: Vec<u32>,
    changed: Vec<u32>,
    changed_bits: BitSet,
    moved: Vec<u32>,
    moved_bits: BitSet,
    stale_tiles: BitSet,
    hits: Vec<u32>,
    scratch: Scratch,
    samples: Vec<f32>,
}

impl Default for LightListBuilder {
    fn default() -> Self {
        LightListBuilder::new()
    }
}

impl LightListBuilder {
    /// A builder with no lists yet; the tile size follows the lights and boxes.
    pub fn new() -> LightListBuilder {
        LightListBuilder {
            tile_size: None,
            rebuild_fraction: 0.3,
            tile: 1.0,
            built: false,
            boxes: Vec::new(),
            shapes: Vec::new(),
            tile_of: Vec::new(),
            tiles: Tiles::default(),
            lists: TileLists::default(),
            stale: BitSet::default(),
            stale_count: 0,
            fresh: TileLists::default(),
            globals: Vec::new(),
            overflow: 0,
            current: Arc::default(),
            spare: Arc::default(),
            generation: 0,
            stats: LightListStats::default(),
            changed_lists: TileLists::default(),
            changed_globals: Vec::new(),
            changed: Vec::new(),
            changed_bits: BitSet::default(),
            moved: Vec::new(),
            moved_bits: BitSet::default(),
            stale_tiles: BitSet::default(),
            hits: Vec::new(),
            scratch: Scratch::default(),
            samples: Vec::new(),
        }
    }

    /// A builder with a fixed level-0 tile size (for tuning; the lists do not depend on it).
    pub fn with_tile_size(tile: f32) -> LightListBuilder {
        assert!(tile > 0.0 && tile.is_finite(), "tile size must be positive");
        LightListBuilder {
            tile_size: Some(tile),
            ..LightListBuilder::new()
        }
    }

    /// An [`update`](Self::update) that finds more than this fraction of the objects, or
    /// of the lights, changed rebuilds instead (default 0.3). 0 always rebuilds, 1 never.
    pub fn set_rebuild_fraction(&mut self, fraction: f32) {
        self.rebuild_fraction = fraction;
    }

    /// The current lists (empty before the first call).
    pub fn lists(&self) -> &ObjectLightLists {
        &self.current
    }

    /// The current lists, shared.
    pub fn shared(&self) -> Arc<ObjectLightLists> {
        self.current.clone()
    }

    /// Bumped whenever the lists are rewritten; equal generations mean equal lists.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    pub fn stats(&self) -> LightListStats {
        self.stats
    }

    /// The level-0 tile size of the current layout.
    pub fn tile_size(&self) -> f32 {
        self.tile
    }

    /// Objects and lights the current lists are for.
    pub fn counts(&self) -> (usize, usize) {
        (self.boxes.len(), self.shapes.len())
    }

    /// Computes every object's list from scratch.
    pub fn rebuild(&mut self, objects: &[Aabb], lights: &[LightData]) -> &ObjectLightLists {
        self.boxes.clear();
        self.boxes.extend_from_slice(objects);
        self.shapes.clear();
        self.shapes.extend(lights.iter().map(LightShape::new));
        self.tile = self
            .tile_size
            .unwrap_or_else(|| choose_tile(&self.shapes, &self.boxes, &mut self.samples));
        self.tiles.layout(&self.boxes, self.tile, &mut self.tile_of);
        self.overflow = 0;
        self.tiles
            .bin(&self.shapes, 0..lights.len() as u32, &mut self.lists);
        self.stale.reset(lights.len());
        self.stale_count = 0;
        self.fresh.clear(self.tiles.count());
        self.globals.clear();
        self.globals
            .extend((0..lights.len() as u32).filter(|&l| is_global(&self.shapes[l as usize])));

        let out = unique(&mut self.spare);
        out.clear();
        let mut tested = 0;
        let src = Sources {
            shapes: &self.shapes,
            lists: &self.lists,
            stale: None,
            globals: &self.globals,
        };
        for o in 0..objects.len() {
            let (b, t) = (&self.boxes[o], self.tile_of[o]);
            tested += list_of(b, t, &src, &mut out.lights, &mut self.scratch);
            out.offsets.push(out.lights.len() as u32);
        }
        self.stats = LightListStats {
            full_rebuild: true,
            lists_rewritten: objects.len(),
            tile_entries: self.lists.entries(),
            entries_tested: tested,
            entries: out.lights.len(),
            ..LightListStats::default()
        };
        self.finish()
    }

    /// Brings the lists up to date with `objects` and `lights`, where only the objects in
    /// `moved_objects` and the lights in `moved_lights` may differ from the previous call
    /// (indices into the new slices; repeats and unchanged entries are fine). Objects and
    /// lights past the previous counts are new; those past the new counts are gone. Any
    /// change of a light that can alter its volume counts (position, direction, range,
    /// outer angle, type); colour and inner angle do not. Equals
    /// [`rebuild`](Self::rebuild)`(objects, lights)`, and does no work when nothing changed.
    pub fn update(
        &mut self,
        objects: &[Aabb],
        lights: &[LightData],
        moved_objects: &[u32],
        moved_lights: &[u32],
    ) -> &ObjectLightLists {
        if !self.built {
            return self.rebuild(objects, lights);
        }
        let (n_old, n) = (self.boxes.len(), objects.len());
        let (l_old, nl) = (self.shapes.len(), lights.len());

        // Lights whose volume changed, appeared or disappeared.
        self.changed.clear();
        self.changed_bits.reset(l_old.max(nl));
        for &l in moved_lights {
            let i = l as usize;
            if i < l_old.min(nl)
                && !self.changed_bits.get(i)
                && !LightShape::new(&lights[i]).same_as(&self.shapes[i])
            {
                self.changed_bits.set(i);
                self.changed.push(l);
            }
        }
        for i in l_old.min(nl)..l_old.max(nl) {
            self.changed_bits.set(i);
            self.changed.push(i as u32);
        }
        self.changed.sort_unstable();

        // Objects whose bounds changed or that appeared.
        self.moved.clear();
        self.moved_bits.reset(n);
        for &o in moved_objects {
            let i = o as usize;
            if i < n_old.min(n) && !self.moved_bits.get(i) && !same_box(&objects[i], &self.boxes[i])
            {
                self.moved_bits.set(i);
                self.moved.push(o);
            }
        }
        for i in n_old..n {
            self.moved_bits.set(i);
            self.moved.push(i as u32);
        }

        if self.changed.is_empty() && self.moved.is_empty() && n == n_old {
            self.stats = LightListStats {
                tile_entries: self.lists.entries(),
                entries: self.current.lights.len(),
                ..LightListStats::default()
            };
            return &self.current;
        }
        let (moved, changed) = (self.moved.len(), self.changed.len());
        let limit = self.rebuild_fraction;
        if moved as f32 > limit * n as f32 || changed as f32 > limit * nl.max(1) as f32 {
            return self.rebuild_counting(objects, lights, moved, changed);
        }

        // Tiles holding the boxes that a changed light may have reached before.
        self.stale_tiles.reset(self.tiles.count());
        let mut stale_everywhere = false;
        for &l in &self.changed {
            let Some(old) = self.shapes.get(l as usize) else {
                continue;
            };
            if old.is_local() {
                let stale = &mut self.stale_tiles;
                self.tiles
                    .for_each_run(old, |first, last| (first..=last).for_each(|t| stale.set(t)));
            } else if !old.is_nothing() {
                stale_everywhere = true;
            }
        }

        // Take in the new boxes and volumes.
        self.boxes.truncate(n);
        self.tile_of.truncate(n);
        for &o in &self.moved {
            if let Some(b) = self.boxes.get_mut(o as usize) {
                *b = objects[o as usize];
            }
        }
        let kept = self.boxes.len();
        self.boxes.extend_from_slice(&objects[kept..]);
        self.tile_of.resize(n, EMPTY);
        for &o in &self.moved {
            let b = &self.boxes[o as usize];
            self.tile_of[o as usize] = self.tiles.place(b).unwrap_or_else(|| {
                // Counted, possibly twice for a box that goes back and forth, until the
                // next rebuild lays tiles over the boxes where they are.
                self.overflow += b.min.is_finite() as usize;
                LOOSE
            });
        }
        if self.overflow > 16 + n / 64 {
            // Too many boxes left their tiles: lay new ones.
            return self.rebuild_counting(objects, lights, moved, changed);
        }
        self.shapes.truncate(nl);
        for &l in &self.changed {
            if let Some(s) = self.shapes.get_mut(l as usize) {
                *s = LightShape::new(&lights[l as usize]);
            }
        }
        let kept = self.shapes.len();
        self.shapes
            .extend(lights[kept..].iter().map(LightShape::new));

        self.changed_globals.clear();
        if !self.changed.is_empty() {
            // Changed lights become stale in the full binning, which is redone only once a
            // quarter of the lights are stale; until then the stale ones are binned apart.
            self.stale.grow(l_old.max(nl));
            for &l in &self.changed {
                if !self.stale.get(l as usize) {
                    self.stale.set(l as usize);
                    self.stale_count += 1;
                }
            }
            if self.stale_count * 4 > nl {
                self.tiles.bin(&self.shapes, 0..nl as u32, &mut self.lists);
                self.stale.reset(nl);
                self.stale_count = 0;
                self.fresh.clear(self.tiles.count());
            } else {
                self.tiles
                    .bin(&self.shapes, self.stale.ones_below(nl), &mut self.fresh);
            }
            self.globals.clear();
            self.globals
                .extend((0..nl as u32).filter(|&l| is_global(&self.shapes[l as usize])));
            let current = self.changed.iter().copied().filter(|&l| (l as usize) < nl);
            self.tiles
                .bin(&self.shapes, current.clone(), &mut self.changed_lists);
            self.changed_globals
                .extend(current.filter(|&l| is_global(&self.shapes[l as usize])));
        } else {
            self.changed_lists.clear(self.tiles.count());
        }

        // Moved boxes get new lists; boxes in tiles that a changed light reached before
        // or reaches now drop the changed lights and merge in those that reach them now;
        // the rest keep their lists.
        let old = &*self.current;
        let out = unique(&mut self.spare);
        out.clear();
        let (mut rewritten, mut tested) = (0, 0);
        let any_changed = !self.changed.is_empty();
        let all = Sources {
            shapes: &self.shapes,
            lists: &self.lists,
            stale: (self.stale_count > 0).then_some((&self.stale, &self.fresh)),
            globals: &self.globals,
        };
        let changed_only = Sources {
            shapes: &self.shapes,
            lists: &self.changed_lists,
            stale: None,
            globals: &self.changed_globals,
        };
        for o in 0..n {
            let b = &self.boxes[o];
            let t = self.tile_of[o];
            if self.moved_bits.get(o) {
                rewritten += 1;
                tested += list_of(b, t, &all, &mut out.lights, &mut self.scratch);
            } else if t == EMPTY || !any_changed {
                out.lights.extend_from_slice(old.for_object(o));
            } else if t == LOOSE
                || stale_everywhere
                || !self.changed_globals.is_empty()
                || self.stale_tiles.get(t as usize)
                || self.changed_lists.len_of(t as usize) > 0
            {
                rewritten += 1;
                // The changed lights that reach the box now, ascending.
                self.hits.clear();
                if t == LOOSE {
                    self.hits.extend(
                        self.changed
                            .iter()
                            .copied()
                            .filter(|&l| (l as usize) < nl && self.shapes[l as usize].touches(b)),
                    );
                } else if self.changed_lists.len_of(t as usize) > 0
                    || !self.changed_globals.is_empty()
                {
                    tested += list_of(b, t, &changed_only, &mut self.hits, &mut self.scratch);
                }
                merge(
                    old.for_object(o),
                    &self.hits,
                    &self.changed_bits,
                    &mut out.lights,
                );
            } else {
                out.lights.extend_from_slice(old.for_object(o));
            }
            out.offsets.push(out.lights.len() as u32);
        }
        self.stats = LightListStats {
            full_rebuild: false,
            lists_rewritten: rewritten,
            moved_objects: moved,
            changed_lights: changed,
            tile_entries: self.lists.entries(),
            entries_tested: tested,
            entries: out.lights.len(),
        };
        self.finish()
    }

    fn rebuild_counting(
        &mut self,
        objects: &[Aabb],
        lights: &[LightData],
        moved: usize,
        changed: usize,
    ) -> &ObjectLightLists {
        self.rebuild(objects, lights);
        (self.stats.moved_objects, self.stats.changed_lights) = (moved, changed);
        &self.current
    }

    /// Publishes the lists just written into `spare`.
    fn finish(&mut self) -> &ObjectLightLists {
        std::mem::swap(&mut self.current, &mut self.spare);
        self.generation = crate::frame::next_generation();
        self.built = true;
        &self.current
    }
}

/// A light tested against every box: it reaches everywhere, or its sphere is not finite.
fn is_global(shape: &LightShape) -> bool {
    !shape.is_local() && !shape.is_nothing()
}

/// Where a box's lights come from: its tile's entries in `lists` (less the `stale`
/// lights, which are found in `fresh` instead), and `globals`, tested directly.
struct Sources<'a> {
    shapes: &'a [LightShape],
    lists: &'a TileLists,
    stale: Option<(&'a BitSet, &'a TileLists)>,
    globals: &'a [u32],
}

#[derive(Clone, Debug, Default)]
struct Scratch {
    hits: Vec<u32>,
    merged: Vec<u32>,
}

/// Appends box `b`'s lights, ascending, to `out`, or every touching light for a loose
/// box. Returns the number of tile entries tested.
fn list_of(b: &Aabb, tile: u32, src: &Sources, out: &mut Vec<u32>, scratch: &mut Scratch) -> usize {
    let shapes = src.shapes;
    let t = match tile {
        EMPTY => return 0,
        LOOSE => {
            out.extend((0..shapes.len() as u32).filter(|&l| shapes[l as usize].touches(b)));
            return 0;
        }
        t => t as usize,
    };
    let from = out.len();
    let mut tested = src.lists.filter(t, b, shapes, out);
    let merge_in = |hits: &[u32], out: &mut Vec<u32>, merged: &mut Vec<u32>| {
        if !hits.is_empty() {
            merged.clear();
            merged.extend_from_slice(&out[from..]);
            out.truncate(from);
            merge_sorted(merged, hits, out);
        }
    };
    if let Some((stale, fresh)) = src.stale {
        let mut kept = from;
        for i in from..out.len() {
            let l = out[i];
            out[kept] = l;
            kept += !stale.get(l as usize) as usize;
        }
        out.truncate(kept);
        scratch.hits.clear();
        tested += fresh.filter(t, b, shapes, &mut scratch.hits);
        merge_in(&scratch.hits, out, &mut scratch.merged);
    }
    if !src.globals.is_empty() {
        scratch.hits.clear();
        scratch.hits.extend(
            src.globals
                .iter()
                .copied()
                .filter(|&l| shapes[l as usize].touches(b)),
        );
        merge_in(&scratch.hits, out, &mut scratch.merged);
    }
    tested
}

/// Two ascending lists without common entries, merged.
fn merge_sorted(a: &[u32], b: &[u32], out: &mut Vec<u32>) {
    let mut j = 0;
    for &x in a {
        while j < b.len() && b[j] < x {
            out.push(b[j]);
            j += 1;
        }
        out.push(x);
    }
    out.extend_from_slice(&b[j..]);
}

/// Bitwise equality, so that a NaN box equals itself.
fn same_box(a: &Aabb, b: &Aabb) -> bool {
    let bits = |b: &Aabb| [b.min.to_array(), b.max.to_array()].map(|v| v.map(f32::to_bits));
    bits(a) == bits(b)
}

/// The lists behind `arc`, replaced by fresh ones if someone else still holds them.
fn unique(arc: &mut Arc<ObjectLightLists>) -> &mut ObjectLightLists {
    if Arc::get_mut(arc).is_none() {
        *arc = Arc::new(ObjectLightLists::new());
    }
    Arc::get_mut(arc).expect("just made unique")
}

/// `old` without the changed lights, merged with `new` (changed lights only, so the two
/// never share an entry), ascending.
fn merge(old: &[u32], new: &[u32], changed: &BitSet, out: &mut Vec<u32>) {
    let base = out.len();
    out.resize(base + old.len() + new.len(), 0);
    let dst = &mut out[base..];
    // Branch-free: every entry is written, only unchanged ones advance.
    let mut k = 0;
    for &l in old {
        dst[k] = l;
        k += !changed.get(l as usize) as usize;
    }
    // Then the (few) new entries, merged in from the back.
    let (mut i, mut w) = (k, k + new.len());
    for &l in new.iter().rev() {
        while i > 0 && dst[i - 1] > l {
            dst[w - 1] = dst[i - 1];
            i -= 1;
            w -= 1;
        }
        dst[w - 1] = l;
        w -= 1;
    }
    out.truncate(base + k + new.len());
}

const TILE_PER_RADIUS: f32 = 1.0;

/// The `q` quantile of at most ~64 evenly spaced samples of the finite, non-negative
/// values (0 when there are none).
fn sampled_quantile(
    values: impl ExactSizeIterator<Item = f32>,
    q: f32,
    samples: &mut Vec<f32>,
) -> f32 {
    let stride = (values.len() / 64).max(1);
    samples.clear();
    samples.extend(
        values
            .step_by(stride)
            .filter(|v| v.is_finite() && *v >= 0.0),
    );
    if samples.is_empty() {
        return 0.0;
    }
    let at = ((samples.len() - 1) as f32 * q) as usize;
    *samples.select_nth_unstable_by(at, f32::total_cmp).1
}

/// Level-0 tile size: the median light radius (a light then lands in a few tiles, and a
/// tile's list is not much longer than what its boxes need), but no smaller than most
/// boxes (the 90th percentile of their largest extent), so that most share level 0.
fn choose_tile(shapes: &[LightShape], boxes: &[Aabb], samples: &mut Vec<f32>) -> f32 {
    let radius = sampled_quantile(
        shapes
            .iter()
            .map(|s| s.bounding_sphere().map_or(f32::NAN, |(_, r)| r)),
        0.5,
        samples,
    );
    let size = sampled_quantile(
        boxes.iter().map(|b| (b.max - b.min).max_element()),
        0.9,
        samples,
    );
    let tile = (TILE_PER_RADIUS * radius).max(size);
    if tile > 0.0 && tile.is_finite() {
        tile
    } else {
        1.0
    }
}
