//! [`LightListBuilder`]: full rebuilds and exact incremental updates of the lists.

use super::ObjectLightLists;
use super::grid::ObjectGrid;
use super::shape::LightShape;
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
    /// Grid queries made (one per light on a rebuild) and boxes they tested in bulk.
    pub queries: usize,
    pub boxes_tested: usize,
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
}

/// Builds [`ObjectLightLists`] for boxes and lights, and keeps them up to date.
///
/// [`rebuild`](Self::rebuild) bins the boxes into a loose multi-level grid (level-0 cells
/// of half the median light radius; larger boxes go to levels with cells twice, four
/// times … as large) and queries it once per light in index order, so each object's
/// hits come out ascending; a counting sort by object turns them into the lists.
///
/// [`update`](Self::update) is told which objects and lights may have moved. It compares
/// those with the copies it keeps (so listing an unchanged one costs a comparison), then
/// queries the grid only with the changed lights (old and new volumes) and queries a
/// small grid of the moved objects with the other lights. Objects untouched by all that
/// keep their lists; the rest are patched. The result equals a rebuild exactly, because
/// every decision is made by the same predicate on the same values.
///
/// Scratch buffers and both list buffers are reused, so a steady stream of updates does
/// not allocate — provided nobody still holds the [`shared`](Self::shared) lists from two
/// calls back (those are written in place once released).
#[derive(Clone, Debug)]
pub struct LightListBuilder {
    cell_size: Option<f32>,
    rebuild_fraction: f32,
    /// Level-0 cell size of the current grid.
    cell: f32,
    built: bool,
    boxes: Vec<Aabb>,
    shapes: Vec<LightShape>,
    grid: ObjectGrid,
    moved_grid: ObjectGrid,
    current: Arc<ObjectLightLists>,
    spare: Arc<ObjectLightLists>,
    generation: u64,
    stats: LightListStats,
    // Scratch.
    /// Object hits, light after light.
    hits: Vec<u32>,
    /// `(light, end of its hits)` for each query, in light order.
    runs: Vec<(u32, u32)>,
    cursor: Vec<u32>,
    /// An update's new hits, by object.
    fresh: ObjectLightLists,
    changed: Vec<u32>,
    changed_bits: BitSet,
    moved: Vec<u32>,
    moved_bits: BitSet,
    dirty: BitSet,
    samples: Vec<f32>,
}

impl Default for LightListBuilder {
    fn default() -> Self {
        LightListBuilder::new()
    }
}

impl LightListBuilder {
    /// A builder with no lists yet; the cell size follows the lights.
    pub fn new() -> LightListBuilder {
        LightListBuilder {
            cell_size: None,
            rebuild_fraction: 0.3,
            cell: 1.0,
            built: false,
            boxes: Vec::new(),
            shapes: Vec::new(),
            grid: ObjectGrid::default(),
            moved_grid: ObjectGrid::default(),
            current: Arc::default(),
            spare: Arc::default(),
            generation: 0,
            stats: LightListStats::default(),
            hits: Vec::new(),
            runs: Vec::new(),
            cursor: Vec::new(),
            fresh: ObjectLightLists::new(),
            changed: Vec::new(),
            changed_bits: BitSet::default(),
            moved: Vec::new(),
            moved_bits: BitSet::default(),
            dirty: BitSet::default(),
            samples: Vec::new(),
        }
    }

    /// A builder with a fixed level-0 cell size (for tuning; the lists do not depend on it).
    pub fn with_cell_size(cell: f32) -> LightListBuilder {
        assert!(cell > 0.0 && cell.is_finite(), "cell size must be positive");
        LightListBuilder {
            cell_size: Some(cell),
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

    /// The level-0 cell size of the current grid.
    pub fn cell_size(&self) -> f32 {
        self.cell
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
        self.cell = self
            .cell_size
            .unwrap_or_else(|| choose_cell(&self.shapes, &self.boxes, &mut self.samples));
        self.grid
            .build(&self.boxes, 0..objects.len() as u32, self.cell);

        self.grid.counts = Default::default();
        self.hits.clear();
        self.runs.clear();
        for (l, shape) in self.shapes.iter().enumerate() {
            self.grid.query(shape, &self.boxes, &mut self.hits);
            self.runs.push((l as u32, self.hits.len() as u32));
        }
        let out = unique(&mut self.spare);
        transpose(objects.len(), &self.runs, &self.hits, &mut self.cursor, out);
        self.stats = LightListStats {
            full_rebuild: true,
            lists_rewritten: objects.len(),
            queries: self.runs.len(),
            boxes_tested: self.grid.counts.boxes,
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
                entries: self.current.lights.len(),
                ..LightListStats::default()
            };
            return &self.current;
        }
        let limit = self.rebuild_fraction;
        if self.moved.len() as f32 > limit * n as f32
            || self.changed.len() as f32 > limit * nl.max(1) as f32
        {
            let moved = (self.moved.len(), self.changed.len());
            self.rebuild(objects, lights);
            (self.stats.moved_objects, self.stats.changed_lights) = moved;
            return &self.current;
        }

        self.grid.counts = Default::default();
        self.moved_grid.counts = Default::default();
        let mut queries = 0;

        // The unmoved objects the changed lights reached before: old volumes, old grid
        // (which holds the unmoved objects' boxes as they still are).
        self.dirty.reset(n);
        for &o in &self.moved {
            self.dirty.set(o as usize);
        }
        self.hits.clear();
        for &l in &self.changed {
            if let Some(shape) = self.shapes.get(l as usize) {
                self.grid.query(shape, &self.boxes, &mut self.hits);
                queries += 1;
            }
        }
        for &o in &self.hits {
            if (o as usize) < n {
                self.dirty.set(o as usize);
            }
        }

        // Take in the new boxes and volumes.
        self.boxes.truncate(n);
        for &o in &self.moved {
            if let Some(b) = self.boxes.get_mut(o as usize) {
                *b = objects[o as usize];
            }
        }
        let kept = self.boxes.len();
        self.boxes.extend_from_slice(&objects[kept..]);
        self.shapes.truncate(nl);
        for &l in &self.changed {
            if let Some(s) = self.shapes.get_mut(l as usize) {
                *s = LightShape::new(&lights[l as usize]);
            }
        }
        let kept = self.shapes.len();
        self.shapes
            .extend(lights[kept..].iter().map(LightShape::new));
        let has_moved = !self.moved.is_empty();
        if has_moved || n != n_old {
            self.grid.build(&self.boxes, 0..n as u32, self.cell);
        }
        if has_moved {
            self.moved_grid
                .build(&self.boxes, self.moved.iter().copied(), self.cell);
        }

        // New hits, light after light: changed lights against every object, the other
        // lights against the moved objects only.
        self.hits.clear();
        self.runs.clear();
        if has_moved {
            for (l, shape) in self.shapes.iter().enumerate() {
                if self.changed_bits.get(l) {
                    self.grid.query(shape, &self.boxes, &mut self.hits);
                } else {
                    self.moved_grid.query(shape, &self.boxes, &mut self.hits);
                }
                self.runs.push((l as u32, self.hits.len() as u32));
            }
        } else {
            for &l in &self.changed {
                if let Some(shape) = self.shapes.get(l as usize) {
                    self.grid.query(shape, &self.boxes, &mut self.hits);
                    self.runs.push((l, self.hits.len() as u32));
                }
            }
        }
        queries += self.runs.len();
        for &o in &self.hits {
            self.dirty.set(o as usize);
        }
        transpose(n, &self.runs, &self.hits, &mut self.cursor, &mut self.fresh);

        // Untouched objects keep their lists, moved ones take their new hits, and the
        // rest drop the changed lights and merge in their new hits.
        let old = &*self.current;
        let out = unique(&mut self.spare);
        out.clear();
        let mut rewritten = 0;
        for o in 0..n {
            if !self.dirty.get(o) {
                out.lights.extend_from_slice(old.for_object(o));
            } else {
                rewritten += 1;
                let new = self.fresh.for_object(o);
                if self.moved_bits.get(o) {
                    out.lights.extend_from_slice(new);
                } else {
                    merge(old.for_object(o), new, &self.changed_bits, &mut out.lights);
                }
            }
            out.offsets.push(out.lights.len() as u32);
        }
        self.stats = LightListStats {
            full_rebuild: false,
            lists_rewritten: rewritten,
            moved_objects: self.moved.len(),
            changed_lights: self.changed.len(),
            queries,
            boxes_tested: self.grid.counts.boxes + self.moved_grid.counts.boxes,
            entries: out.lights.len(),
        };
        self.finish()
    }

    /// Publishes the lists just written into `spare`.
    fn finish(&mut self) -> &ObjectLightLists {
        std::mem::swap(&mut self.current, &mut self.spare);
        self.generation += 1;
        self.built = true;
        &self.current
    }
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

/// Counting sort of light-major hits into per-object lists. Lights arrive in ascending
/// order, so every list comes out ascending.
fn transpose(
    objects: usize,
    runs: &[(u32, u32)],
    hits: &[u32],
    cursor: &mut Vec<u32>,
    out: &mut ObjectLightLists,
) {
    out.offsets.clear();
    out.offsets.resize(objects + 1, 0);
    for &o in hits {
        out.offsets[o as usize + 1] += 1;
    }
    for i in 0..objects {
        out.offsets[i + 1] += out.offsets[i];
    }
    cursor.clear();
    cursor.extend_from_slice(&out.offsets[..objects]);
    out.lights.clear();
    out.lights.resize(hits.len(), 0);
    let mut start = 0;
    for &(light, end) in runs {
        for &o in &hits[start..end as usize] {
            let at = &mut cursor[o as usize];
            out.lights[*at as usize] = light;
            *at += 1;
        }
        start = end as usize;
    }
}

/// `old` without the changed lights, merged with `new` (changed lights only, so the two
/// never share an entry), ascending.
fn merge(old: &[u32], new: &[u32], changed: &BitSet, out: &mut Vec<u32>) {
    let mut j = 0;
    for &l in old {
        if changed.get(l as usize) {
            continue;
        }
        while j < new.len() && new[j] < l {
            out.push(new[j]);
            j += 1;
        }
        out.push(l);
    }
    out.extend_from_slice(&new[j..]);
}

/// Median of at most ~64 evenly spaced samples.
fn sampled_median(values: impl ExactSizeIterator<Item = f32>, samples: &mut Vec<f32>) -> f32 {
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
    let mid = samples.len() / 2;
    *samples.select_nth_unstable_by(mid, f32::total_cmp).1
}

/// Level-0 cell size: half the median light radius, which keeps a query to a few rows of
/// cells; the boxes' median size when no light has a radius.
fn choose_cell(shapes: &[LightShape], boxes: &[Aabb], samples: &mut Vec<f32>) -> f32 {
    let radius = sampled_median(
        shapes
            .iter()
            .map(|s| s.bounding_sphere().map_or(f32::NAN, |(_, r)| r)),
        samples,
    );
    let cell = if radius > 0.0 {
        0.5 * radius
    } else {
        sampled_median(boxes.iter().map(|b| (b.max - b.min).max_element()), samples)
    };
    if cell > 0.0 && cell.is_finite() {
        cell
    } else {
        1.0
    }
}
