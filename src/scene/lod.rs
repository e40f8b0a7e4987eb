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
    /// The simplifier's reported error, in object-space units (metres before the
    /// instance's scale): how far the level's surface may lie from the full mesh.
    pub error: f32,
}

/// Fractions of the full mesh's triangles the levels aim at, finest first.
pub const LOD_TARGETS: [f32; 3] = [0.5, 0.25, 0.12];

/// The largest error a level may have, relative to the mesh's extent (meshoptimizer's
/// `simplify_scale`); a level that cannot reach its triangle target within it stops
/// the chain.
pub const MAX_RELATIVE_ERROR: f32 = 0.1;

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
        let error = error * scale;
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

impl MeshData {
    /// Generates [`MeshData::lods`] ([`generate`]).
    pub fn with_lods(mut self) -> MeshData {
        self.lods = generate(&self);
        self
    }
}
