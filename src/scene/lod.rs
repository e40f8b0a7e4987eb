//! Simplified levels of detail of a mesh, generated at load with meshoptimizer.
//!
//! Each level is an index list over the mesh's own vertices (the simplifier only
//! removes vertices), so a level shares the vertex buffer of the full mesh. The
//! simplifier keeps open borders fixed (`LockBorder`: silhouettes of open meshes, the
//! edges of planes) and treats vertices split by UV or normal seams as seams, weighing
//! normals and UVs into its error so that seams and shading stay in place.

use super::MeshData;

/// One simplified level of a mesh.
#[derive(Clone, Debug, PartialEq)]
pub struct MeshLod {
    /// Triangle list over the mesh's vertices, in vertex-cache order.
    pub indices: Vec<u32>,
    /// How far the level's surface may lie from the full mesh, in object-space units
    /// (metres before the instance's scale): the simplifier's reported error times
    /// [`ERROR_MARGIN`].
    pub error: f32,
}

/// Fractions of the full mesh's triangles the levels aim at, finest first.
pub const LOD_TARGETS: [f32; 3] = [0.5, 0.25, 0.12];

/// The largest error a level may have, relative to the mesh's extent (meshoptimizer's
/// `simplify_scale`); a level that cannot reach its triangle target within it stops
/// the chain.
pub const MAX_RELATIVE_ERROR: f32 = 0.25;

/// The simplifier's error is a quadric estimate, not a bound (on the arena's sphere the
/// surfaces lie up to 1.8 times it apart): a level's stored error is the larger of it and
/// the distance measured both ways between the level and the full surface (at vertices,
/// edge midpoints and triangle centres). Points farther than this many times the
/// reported error reject the level.
pub const SEARCH_FACTOR: f32 = 4.0;

/// Meshes with fewer triangles than this get no levels (a box, a quad).
pub const MIN_TRIANGLES: usize = 64;

/// Weights of the normal (3) and UV (2) attributes against position in the error.
const ATTRIBUTE_WEIGHTS: [f32; 5] = [0.5, 0.5, 0.5, 0.5, 0.5];

/// The mesh's simplified levels, coarser and coarser: each has fewer triangles than
/// the one before (at least 10 % fewer), at most [`MAX_RELATIVE_ERROR`] of the extent.
/// A mesh that cannot be simplified (too small, malformed indices) gets none.
pub fn generate(mesh: &MeshData) -> Vec<MeshLod> {
    let n = mesh.positions.len();
    let tris = mesh.indices.len() / 3;
    if tris < MIN_TRIANGLES
        || !mesh.indices.len().is_multiple_of(3)
        || mesh.normals.len() != n
        || mesh.uvs.len() != n
        || mesh.indices.iter().any(|&i| i as usize >= n)
        || mesh.positions.iter().flatten().any(|c| !c.is_finite())
    {
        return Vec::new();
    }
    let positions: &[u8] = bytemuck::cast_slice(&mesh.positions);
    let Ok(adapter) = meshopt::VertexDataAdapter::new(positions, 12, 0) else {
        return Vec::new();
    };
    let scale = meshopt::simplify_scale(&adapter);
    let mut attributes = Vec::with_capacity(n * 5);
    for i in 0..n {
        let a = [
            mesh.normals[i][0],
            mesh.normals[i][1],
            mesh.normals[i][2],
            mesh.uvs[i][0],
            mesh.uvs[i][1],
        ];
        attributes.extend(a.map(|x| if x.is_finite() { x } else { 0.0 }));
    }
    let locks = vec![false; n];
    let mut lods: Vec<MeshLod> = Vec::new();
    let mut previous = mesh.indices.len();
    for target in LOD_TARGETS {
        let target_count = ((tris as f32 * target) as usize).max(1) * 3;
        let mut error = 0.0f32;
        let simplified = meshopt::simplify_with_attributes_and_locks(
            &mesh.indices,
            &adapter,
            &attributes,
            &ATTRIBUTE_WEIGHTS,
            5 * size_of::<f32>(),
            &locks,
            target_count,
            MAX_RELATIVE_ERROR,
            meshopt::SimplifyOptions::LockBorder,
            Some(&mut error),
        );
        // The error bound stopped it well short of the target: no coarser level.
        if simplified.is_empty() || simplified.len() * 10 > previous * 9 {
            break;
        }
        previous = simplified.len();
        let indices = meshopt::optimize_vertex_cache(&simplified, n);
        let reported = error * scale;
        let radius = (reported * SEARCH_FACTOR).max(scale * 1e-4);
        let measured = surface_distance(&mesh.positions, &indices, &mesh.indices, radius).max(
            surface_distance(&mesh.positions, &mesh.indices, &indices, radius),
        );
        if !measured.is_finite() || measured > MAX_RELATIVE_ERROR * scale {
            break;
        }
        let error = reported.max(measured);
        // Each level's error covers the finer ones' (they are all measured against the
        // full mesh, and selection assumes coarser never means more exact).
        let error = lods.last().map_or(error, |l: &MeshLod| l.error.max(error));
        lods.push(MeshLod { indices, error });
        if previous > target_count * 3 / 2 {
            break;
        }
    }
    lods
}

/// The largest distance from a sample point of triangles `from` (vertices, edge
/// midpoints, centres) to the surface of triangles `to`, found through a
/// bounding-volume hierarchy; infinite when some point has no triangle of `to` within
/// `radius`.
pub fn surface_distance(positions: &[[f32; 3]], from: &[u32], to: &[u32], radius: f32) -> f32 {
    use glam::Vec3;
    let v = |i: u32| Vec3::from(positions[i as usize]);
    if to.len() < 3 || !(radius > 0.0) {
        return f32::INFINITY;
    }
    // A triangle far larger than the search radius (over 512 radius-sized cells once
    // grown by it): no measurement, so no level. Such levels' measurements cost the
    // most and pay the least (third-party spheres of big triangles took 30 s to load).
    // (in i64: cells of far-out or non-finite points saturate to i32's ends)
    let cell = |p: Vec3| (p / radius).floor().as_ivec3().as_i64vec3();
    for t in to.chunks_exact(3) {
        let (a, b, c) = (v(t[0]), v(t[1]), v(t[2]));
        let span = cell(a.max(b).max(c) + radius) - cell(a.min(b).min(c) - radius) + 1;
        if span.min_element() <= 0 || span.x * span.y * span.z > 512 {
            return f32::INFINITY;
        }
    }
    let bvh = Bvh::new(
        to.chunks_exact(3)
            .map(|t| [v(t[0]), v(t[1]), v(t[2])])
            .collect(),
    );
    let mut worst = 0.0f32;
    let mut stack = Vec::new();
    for tri in from.chunks_exact(3) {
        let (a, b, c) = (v(tri[0]), v(tri[1]), v(tri[2]));
        for p in [
            a,
            b,
            c,
            (a + b) * 0.5,
            (b + c) * 0.5,
            (c + a) * 0.5,
            (a + b + c) / 3.0,
        ] {
            let d = bvh.nearest(p, radius, &mut stack);
            if !(d <= radius) {
                return f32::INFINITY;
            }
            worst = worst.max(d);
        }
    }
    worst
}

/// A bounding-volume hierarchy over triangles for nearest-surface queries.
struct Bvh {
    triangles: Vec<[glam::Vec3; 3]>,
    /// (bounds low, bounds high, first child or first triangle, triangle count; 0: inner
    /// node whose children are `first` and `first + 1`)
    nodes: Vec<(glam::Vec3, glam::Vec3, u32, u32)>,
}

impl Bvh {
    fn new(mut triangles: Vec<[glam::Vec3; 3]>) -> Bvh {
        let mut bvh = Bvh {
            triangles: Vec::new(),
            nodes: vec![(glam::Vec3::ZERO, glam::Vec3::ZERO, 0, 0)],
        };
        let mut stack = vec![(0usize, 0usize, triangles.len())];
        while let Some((node, start, end)) = stack.pop() {
            let part = &mut triangles[start..end];
            let (lo, hi) = part.iter().flatten().fold(
                (glam::Vec3::INFINITY, glam::Vec3::NEG_INFINITY),
                |(lo, hi), &p| (lo.min(p), hi.max(p)),
            );
            if part.len() <= 4 {
                bvh.nodes[node] = (lo, hi, start as u32, part.len() as u32);
                continue;
            }
            let centre = |t: &[glam::Vec3; 3]| t[0] + t[1] + t[2];
            let extent = hi - lo;
            let axis = if extent.x >= extent.y && extent.x >= extent.z {
                0
            } else if extent.y >= extent.z {
                1
            } else {
                2
            };
            let mid = part.len() / 2;
            part.select_nth_unstable_by(mid, |a, b| centre(a)[axis].total_cmp(&centre(b)[axis]));
            let first = bvh.nodes.len();
            bvh.nodes.push((lo, hi, 0, 0));
            bvh.nodes.push((lo, hi, 0, 0));
            bvh.nodes[node] = (lo, hi, first as u32, 0);
            stack.push((first, start, start + mid));
            stack.push((first + 1, start + mid, end));
        }
        bvh.triangles = triangles;
        bvh
    }

    /// Distance from `p` to the nearest triangle, or infinity when none is within
    /// `limit`.
    fn nearest(&self, p: glam::Vec3, limit: f32, stack: &mut Vec<usize>) -> f32 {
        let box_distance =
            |lo: glam::Vec3, hi: glam::Vec3| (lo - p).max(p - hi).max(glam::Vec3::ZERO).length();
        let mut best = f32::INFINITY;
        stack.clear();
        stack.push(0);
        while let Some(n) = stack.pop() {
            let (lo, hi, first, count) = self.nodes[n];
            if !(box_distance(lo, hi) <= best.min(limit)) {
                continue;
            }
            if count > 0 {
                for t in &self.triangles[first as usize..(first + count) as usize] {
                    best = best.min(point_triangle(p, t[0], t[1], t[2]));
                }
            } else {
                let (a, b) = (first as usize, first as usize + 1);
                let da = box_distance(self.nodes[a].0, self.nodes[a].1);
                let db = box_distance(self.nodes[b].0, self.nodes[b].1);
                // The nearer child is searched first (pushed last).
                if da < db {
                    stack.extend([b, a]);
                } else {
                    stack.extend([a, b]);
                }
            }
        }
        if best <= limit { best } else { f32::INFINITY }
    }
}

/// Distance from `p` to triangle `abc` (degenerate ones: to their edges).
fn point_triangle(p: glam::Vec3, a: glam::Vec3, b: glam::Vec3, c: glam::Vec3) -> f32 {
    let seg = |u: glam::Vec3, w: glam::Vec3| {
        let d = w - u;
        let t = if d.length_squared() > 0.0 {
            ((p - u).dot(d) / d.length_squared()).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (p - (u + d * t)).length()
    };
    let edges = || seg(a, b).min(seg(b, c)).min(seg(c, a));
    let n = (b - a).cross(c - a);
    if n.length_squared() < 1e-20 {
        return edges();
    }
    let n = n.normalize();
    let q = p - n * n.dot(p - a);
    let inside = [(a, b), (b, c), (c, a)]
        .iter()
        .all(|&(u, w)| (w - u).cross(q - u).dot(n) >= 0.0);
    if inside { (p - q).length() } else { edges() }
}

impl MeshData {
    /// Generates [`MeshData::lods`] ([`generate`]).
    pub fn with_lods(mut self) -> MeshData {
        self.lods = generate(&self);
        self
    }
}
