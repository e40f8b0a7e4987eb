//! Per-object light lists: for every object, the sorted indices of the lights whose
//! volume touches its world-space bounds, for forward shading with many lights.
//!
//! [`LightListBuilder`] lays loose tiles over the objects, bins every light into the tiles
//! it may reach (in index order, so each tile's list is sorted), and tests each object
//! only against its tile's list — never an objects × lights loop.
//! [`LightListBuilder::update`] redoes only what the moved lights and objects affect, and
//! produces exactly what a rebuild would. [`LightShape`] defines the volumes and the exact
//! predicate ([`light_touches_aabb`]) that decides membership.
//!
//! Pure CPU code over plain data ([`Aabb`], [`LightData`]), single-threaded; the ECS runs
//! it in [`LamplightSet::LightLists`](crate::ecs::LamplightSet::LightLists).

mod builder;
mod shape;
mod tiles;

pub use builder::{LightListBuilder, LightListStats};
pub use shape::{LightShape, light_touches_aabb};
#[doc(hidden)]
pub use tiles::force_baseline_simd;

use crate::frame::LightData;
use crate::math::Aabb;
use std::fmt;

/// Light indices per object in compressed sparse rows: object `i`'s lights are
/// `lights[offsets[i]..offsets[i + 1]]`, ascending and without repeats.
#[derive(Clone, PartialEq, Eq)]
pub struct ObjectLightLists {
    offsets: Vec<u32>,
    lights: Vec<u32>,
}

impl Default for ObjectLightLists {
    fn default() -> Self {
        ObjectLightLists::new()
    }
}

impl fmt::Debug for ObjectLightLists {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ObjectLightLists")
            .field("objects", &self.len())
            .field("entries", &self.lights.len())
            .field("max_per_object", &self.max_per_object())
            .finish()
    }
}

impl ObjectLightLists {
    /// No objects.
    pub fn new() -> ObjectLightLists {
        ObjectLightLists {
            offsets: vec![0],
            lights: Vec::new(),
        }
    }

    /// Lists from one iterator of light indices per object; each list must be ascending.
    pub fn from_lists<L, I>(lists: L) -> ObjectLightLists
    where
        L: IntoIterator<Item = I>,
        I: IntoIterator<Item = u32>,
    {
        let mut out = ObjectLightLists::new();
        for list in lists {
            out.push_object(list);
        }
        out
    }

    /// The lists of the brute-force objects × lights loop over [`light_touches_aabb`]:
    /// the reference the builder must equal, and a baseline for its speed.
    pub fn brute_force(objects: &[Aabb], lights: &[LightData]) -> ObjectLightLists {
        let shapes: Vec<LightShape> = lights.iter().map(LightShape::new).collect();
        ObjectLightLists::from_lists(objects.iter().map(|b| {
            shapes
                .iter()
                .enumerate()
                .filter(move |(_, s)| s.touches(b))
                .map(|(l, _)| l as u32)
        }))
    }

    /// Appends an object with the given (ascending) light indices.
    pub fn push_object(&mut self, lights: impl IntoIterator<Item = u32>) {
        self.lights.extend(lights);
        debug_assert!(
            self.lights[*self.offsets.last().unwrap() as usize..]
                .windows(2)
                .all(|w| w[0] < w[1]),
            "light lists are ascending"
        );
        self.offsets.push(self.lights.len() as u32);
    }

    /// Number of objects.
    pub fn len(&self) -> usize {
        self.offsets.len() - 1
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The lights touching object `i`, ascending.
    pub fn for_object(&self, i: usize) -> &[u32] {
        &self.lights[self.offsets[i] as usize..self.offsets[i + 1] as usize]
    }

    /// Every object's list in order.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = &[u32]> + '_ {
        self.offsets
            .windows(2)
            .map(|w| &self.lights[w[0] as usize..w[1] as usize])
    }

    /// `len() + 1` offsets into [`lights`](Self::lights), starting at 0.
    pub fn offsets(&self) -> &[u32] {
        &self.offsets
    }

    /// All lists back to back.
    pub fn lights(&self) -> &[u32] {
        &self.lights
    }

    /// The longest list (picks the shader variant).
    pub fn max_per_object(&self) -> usize {
        self.offsets
            .windows(2)
            .map(|w| (w[1] - w[0]) as usize)
            .max()
            .unwrap_or(0)
    }

    /// The first object where `self` and `expected` differ, and how; `None` when equal.
    pub fn first_mismatch(&self, expected: &ObjectLightLists) -> Option<ListMismatch> {
        if self.len() != expected.len() {
            return Some(ListMismatch::ObjectCount {
                actual: self.len(),
                expected: expected.len(),
            });
        }
        let object = (0..self.len()).find(|&i| self.for_object(i) != expected.for_object(i))?;
        let (actual, expected) = (self.for_object(object), expected.for_object(object));
        Some(ListMismatch::Object {
            object,
            missing: expected
                .iter()
                .copied()
                .filter(|l| !actual.contains(l))
                .collect(),
            extra: actual
                .iter()
                .copied()
                .filter(|l| !expected.contains(l))
                .collect(),
            actual: actual.to_vec(),
            expected: expected.to_vec(),
        })
    }

    fn clear(&mut self) {
        self.offsets.clear();
        self.offsets.push(0);
        self.lights.clear();
    }
}

/// How two sets of lists differ; see [`ObjectLightLists::first_mismatch`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ListMismatch {
    ObjectCount {
        actual: usize,
        expected: usize,
    },
    /// Object `object`'s lists differ: `missing` are expected but absent, `extra` present
    /// but not expected (both empty when only the order or repeats differ).
    Object {
        object: usize,
        missing: Vec<u32>,
        extra: Vec<u32>,
        actual: Vec<u32>,
        expected: Vec<u32>,
    },
}

impl fmt::Display for ListMismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ListMismatch::ObjectCount { actual, expected } => {
                write!(f, "{actual} objects, expected {expected}")
            }
            ListMismatch::Object {
                object,
                missing,
                extra,
                actual,
                expected,
            } => write!(
                f,
                "object {object}: missing lights {missing:?}, extra lights {extra:?} \
                 (got {actual:?}, expected {expected:?})"
            ),
        }
    }
}
