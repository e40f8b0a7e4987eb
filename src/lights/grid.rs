//! A loose, multi-level uniform grid over object boxes, queried with light spheres.
//!
//! Each object lives in exactly one cell: the cell of its centre, on the level whose cell
//! size (`cell · 2^k`) is the first at least as large as its largest extent. A level's
//! cells may therefore hold boxes that stick out by up to `reach` (the level's largest
//! half-extent per axis), and a query widens its range by that much. Cells are stored
//! x-fastest, so one (y, z) row of a query's range is one contiguous run of members,
//! whose boxes are tested eight at a time from structure-of-arrays storage.
//!
//! Boxes that are empty are left out (no light reaches them); boxes with non-finite
//! coordinates, or too large for the top level, are kept in a `loose` list and tested
//! one by one.

use super::shape::{LightShape, axis_gap};
use crate::math::Aabb;
use glam::Vec3;

/// Levels `0..=MAX_LEVEL`, cell sizes `cell · 2^k`.
const MAX_LEVEL: usize = 24;
/// Boxes tested per step; the structure-of-arrays storage is padded by this much.
pub(crate) const LANES: usize = 8;
/// Boxes centred farther out than this on some axis are kept loose.
const FAR: f32 = 1e15;

#[derive(Clone, Debug, Default)]
struct Level {
    members: usize,
    center_min: Vec3,
    center_max: Vec3,
    /// Largest half-extent of the level's boxes, per axis.
    reach: Vec3,
    origin: Vec3,
    cell: f32,
    inv_cell: f32,
    dims: [usize; 3],
    /// First cell of this level in the grid's cell numbering.
    base: usize,
}

impl Level {
    fn reset(&mut self) {
        self.members = 0;
        self.center_min = Vec3::INFINITY;
        self.center_max = Vec3::NEG_INFINITY;
        self.reach = Vec3::ZERO;
    }

    fn cell_index(&self, center: Vec3) -> usize {
        let f = ((center - self.origin) * self.inv_cell).floor();
        // `as usize` saturates: negative and NaN give 0.
        let ix = (f.x as usize).min(self.dims[0] - 1);
        let iy = (f.y as usize).min(self.dims[1] - 1);
        let iz = (f.z as usize).min(self.dims[2] - 1);
        self.base + (iz * self.dims[1] + iy) * self.dims[0] + ix
    }
}

/// Counts of the work a query did, for profiling.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct QueryCounts {
    pub rows: usize,
    pub boxes: usize,
}

#[derive(Clone, Debug, Default)]
pub(crate) struct ObjectGrid {
    levels: Vec<Level>,
    /// Levels with members, ascending.
    active: Vec<usize>,
    /// Start of each cell's run in the member arrays (all levels), plus the end.
    cell_start: Vec<u32>,
    min_x: Vec<f32>,
    min_y: Vec<f32>,
    min_z: Vec<f32>,
    max_x: Vec<f32>,
    max_y: Vec<f32>,
    max_z: Vec<f32>,
    /// Object index of each member, in cell order.
    ids: Vec<u32>,
    /// Members that are tested one by one.
    loose: Vec<u32>,
    /// Every member (gridded and loose), for lights that are not binned.
    all: Vec<u32>,
    // Build scratch.
    gridded: Vec<u32>,
    gridded_cell: Vec<u32>,
    cursor: Vec<u32>,
    pub counts: QueryCounts,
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

impl ObjectGrid {
    /// Bins `members` (indices into `boxes`) with level-0 cells of size `cell`.
    pub fn build(&mut self, boxes: &[Aabb], members: impl Iterator<Item = u32>, cell: f32) {
        if self.levels.len() != MAX_LEVEL + 1 {
            self.levels = vec![Level::default(); MAX_LEVEL + 1];
        }
        for level in &mut self.levels {
            level.reset();
        }
        self.loose.clear();
        self.all.clear();
        self.gridded.clear();
        self.gridded_cell.clear();
        let inv_cell = 1.0 / cell;

        // Classify, and gather each level's centre bounds and reach.
        for o in members {
            let b = &boxes[o as usize];
            if b.is_empty() {
                continue;
            }
            self.all.push(o);
            let size = b.max - b.min;
            let center = b.center();
            let k = level_of(size.max_element() * inv_cell);
            // Non-finite boxes, boxes too large for the top level, and boxes so far out
            // that cell arithmetic would overflow are tested one by one.
            let finite = b.min.is_finite() && b.max.is_finite();
            if !finite || k > MAX_LEVEL || center.abs().max_element() > FAR {
                self.loose.push(o);
                continue;
            }
            let level = &mut self.levels[k];
            level.members += 1;
            level.center_min = level.center_min.min(center);
            level.center_max = level.center_max.max(center);
            level.reach = level.reach.max(0.5 * size);
            self.gridded.push(o);
            // The level, until cells are numbered.
            self.gridded_cell.push(k as u32);
        }

        // Size each level's grid over its centres, at most a few cells per member.
        self.active.clear();
        let mut cells = 0;
        for (k, level) in self.levels.iter_mut().enumerate() {
            if level.members == 0 {
                continue;
            }
            self.active.push(k);
            let span = level.center_max - level.center_min;
            let cap = 8 * level.members + 4096;
            let mut size = cell * (1u64 << k) as f32;
            let dims = loop {
                let d = (span / size).floor() + 1.0;
                let dims = [d.x as usize, d.y as usize, d.z as usize];
                if (d.x * d.y * d.z) as f64 <= cap as f64 {
                    break dims;
                }
                size *= 1.5;
            };
            level.origin = level.center_min;
            level.cell = size;
            level.inv_cell = 1.0 / size;
            level.dims = dims;
            level.base = cells;
            cells += dims[0] * dims[1] * dims[2];
        }

        // Counting sort of the gridded members by cell.
        self.cell_start.clear();
        self.cell_start.resize(cells + 1, 0);
        for (o, slot) in self.gridded.iter().zip(self.gridded_cell.iter_mut()) {
            let b = &boxes[*o as usize];
            let cell = self.levels[*slot as usize].cell_index(b.center());
            *slot = cell as u32;
            self.cell_start[cell + 1] += 1;
        }
        for i in 0..cells {
            self.cell_start[i + 1] += self.cell_start[i];
        }
        let n = self.gridded.len();
        self.cursor.clear();
        self.cursor.extend_from_slice(&self.cell_start[..cells]);
        // Padding boxes are empty, and every query masks them off anyway.
        for (v, pad) in [
            (&mut self.min_x, f32::INFINITY),
            (&mut self.min_y, f32::INFINITY),
            (&mut self.min_z, f32::INFINITY),
            (&mut self.max_x, f32::NEG_INFINITY),
            (&mut self.max_y, f32::NEG_INFINITY),
            (&mut self.max_z, f32::NEG_INFINITY),
        ] {
            v.clear();
            v.resize(n + LANES, pad);
        }
        self.ids.clear();
        self.ids.resize(n + LANES, u32::MAX);
        for (&o, &cell) in self.gridded.iter().zip(&self.gridded_cell) {
            let at = self.cursor[cell as usize] as usize;
            self.cursor[cell as usize] += 1;
            let b = &boxes[o as usize];
            self.min_x[at] = b.min.x;
            self.min_y[at] = b.min.y;
            self.min_z[at] = b.min.z;
            self.max_x[at] = b.max.x;
            self.max_y[at] = b.max.y;
            self.max_z[at] = b.max.z;
            self.ids[at] = o;
        }
    }

    /// Appends to `out` every member whose box `shape` touches (by [`LightShape::touches`]).
    pub fn query(&mut self, shape: &LightShape, boxes: &[Aabb], out: &mut Vec<u32>) {
        if shape.is_nothing() {
            return;
        }
        if !shape.is_local() {
            out.extend(
                self.all
                    .iter()
                    .copied()
                    .filter(|&o| shape.touches(&boxes[o as usize])),
            );
            return;
        }
        let (center, radius) = shape.bounding_sphere().expect("local lights have a sphere");
        let radius2 = shape.radius2();
        let cone = shape.is_cone();
        for &k in &self.active {
            let level = &self.levels[k];
            // Rounding slack, far above the few ulps the cell arithmetic can be off by.
            let pad =
                1e-5 * (center.abs() + level.origin.abs() + level.reach + (radius + level.cell));
            let grow = level.reach + pad + radius;
            let lo = ((center - grow - level.origin) * level.inv_cell).floor();
            let hi = ((center + grow - level.origin) * level.inv_cell).floor();
            let d = level.dims;
            if hi.x < 0.0
                || hi.y < 0.0
                || hi.z < 0.0
                || lo.x >= d[0] as f32
                || lo.y >= d[1] as f32
                || lo.z >= d[2] as f32
            {
                continue;
            }
            let (x0, y0, z0) = (lo.x as usize, lo.y as usize, lo.z as usize);
            let x1 = (hi.x as usize).min(d[0] - 1);
            let y1 = (hi.y as usize).min(d[1] - 1);
            let z1 = (hi.z as usize).min(d[2] - 1);
            for z in z0..=z1 {
                for y in y0..=y1 {
                    let row = level.base + (z * d[1] + y) * d[0];
                    let start = self.cell_start[row + x0] as usize;
                    let end = self.cell_start[row + x1 + 1] as usize;
                    if start == end {
                        continue;
                    }
                    self.counts.rows += 1;
                    self.counts.boxes += end - start;
                    self.run(shape, center, radius2, cone, start, end, out);
                }
            }
        }
        out.extend(
            self.loose
                .iter()
                .copied()
                .filter(|&o| shape.touches(&boxes[o as usize])),
        );
    }

    /// Tests the members `start..end` against the sphere, eight at a time, and cones
    /// further one by one.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn run(
        &self,
        shape: &LightShape,
        center: Vec3,
        radius2: f32,
        cone: bool,
        start: usize,
        end: usize,
        out: &mut Vec<u32>,
    ) {
        let mut i = start;
        while i < end {
            let mut mask = self.sphere_mask(i, center, radius2);
            let left = end - i;
            if left < LANES {
                mask &= (1u32 << left) - 1;
            }
            while mask != 0 {
                let j = i + mask.trailing_zeros() as usize;
                mask &= mask - 1;
                if cone {
                    let b = Aabb {
                        min: Vec3::new(self.min_x[j], self.min_y[j], self.min_z[j]),
                        max: Vec3::new(self.max_x[j], self.max_y[j], self.max_z[j]),
                    };
                    if !shape.cone_rest(&b) {
                        continue;
                    }
                }
                out.push(self.ids[j]);
            }
            i += LANES;
        }
    }

    /// Bit `k` set when member `i + k`'s box is within the sphere: the same arithmetic,
    /// in the same order, as [`box_distance2`](super::shape::box_distance2).
    #[inline(always)]
    fn sphere_mask(&self, i: usize, c: Vec3, radius2: f32) -> u32 {
        let lane = |v: &[f32]| -> [f32; LANES] { v[i..i + LANES].try_into().unwrap() };
        let (min_x, min_y, min_z) = (lane(&self.min_x), lane(&self.min_y), lane(&self.min_z));
        let (max_x, max_y, max_z) = (lane(&self.max_x), lane(&self.max_y), lane(&self.max_z));
        let mut d2 = [0.0f32; LANES];
        for k in 0..LANES {
            let gx = axis_gap(min_x[k], max_x[k], c.x);
            let gy = axis_gap(min_y[k], max_y[k], c.y);
            let gz = axis_gap(min_z[k], max_z[k], c.z);
            d2[k] = gx * gx + gy * gy + gz * gz;
        }
        let mut mask = 0;
        for (k, d) in d2.iter().enumerate() {
            mask |= ((*d <= radius2) as u32) << k;
        }
        mask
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
