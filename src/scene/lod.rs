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
/// midpoints, centres) to the surface of triangles `to`; infinite when some point has
/// no triangle of `to` within `radius`.
pub fn surface_distance(positions: &[[f32; 3]], from: &[u32], to: &[u32], radius: f32) -> f32 {
    use glam::Vec3;
    use std::collections::HashMap;
    let v = |i: u32| Vec3::from(positions[i as usize]);
    let cell = |p: Vec3| (p / radius).floor().as_ivec3();
    // Each triangle of `to` in every cell its bounds, grown by `radius`, touch.
    let mut grid: HashMap<glam::IVec3, Vec<u32>> = HashMap::new();
    for (t, tri) in to.chunks_exact(3).enumerate() {
        let (a, b, c) = (v(tri[0]), v(tri[1]), v(tri[2]));
        let (lo, hi) = (
            cell(a.min(b).min(c) - radius),
            cell(a.max(b).max(c) + radius),
        );
        // A triangle far larger than the search radius (a mangled or huge mesh): no
        // measurement, so no level, rather than a grid of millions of cells.
        // (in i64: cells of far-out or non-finite points saturate to i32's ends, where
        // an i32 difference wraps)
        let span = hi.as_i64vec3() - lo.as_i64vec3() + 1;
        if span.min_element() <= 0 || span.x * span.y * span.z > 512 {
            return f32::INFINITY;
        }
        for x in lo.x..=hi.x {
            for y in lo.y..=hi.y {
                for z in lo.z..=hi.z {
                    grid.entry(glam::IVec3::new(x, y, z))
                        .or_default()
                        .push(t as u32);
                }
            }
        }
    }
    let mut worst = 0.0f32;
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
            let d = grid.get(&cell(p)).map_or(f32::INFINITY, |ts| {
                ts.iter()
                    .map(|&t| {
                        let k = 3 * t as usize;
                        point_triangle(p, v(to[k]), v(to[k + 1]), v(to[k + 2]))
                    })
                    .fold(f32::INFINITY, f32::min)
            });
            if d > radius {
                return f32::INFINITY;
            }
            worst = worst.max(d);
        }
    }
    worst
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
