//! Lightmap UVs and atlas layout.
//!
//! A mesh with `TEXCOORD_1` keeps it (overlaps are measured and reported); otherwise
//! its triangles are grouped into charts — connected across manifold edges, normals
//! within ~37° of the chart's first triangle — each projected onto its plane at the
//! texel density. Charts are shelf-packed into one block per instance with `padding`
//! texels around each, and blocks are shelf-packed into atlases. No maintained Rust
//! crate does charting and packing without a C++ build (`xatlas` bindings need one),
//! so this small planar charter and shelf packer are our own.

use super::BakeError;
use super::manifest::UvSource;
use crate::reference::sampling::basis;
use crate::scene::MeshData;
use glam::{Mat3, Mat4, Vec2, Vec3};
use std::collections::HashMap;

/// Normals of one chart stay within this cosine of its first triangle's.
const CHART_COS: f32 = 0.8;
/// Upper bound on texels of one bake (all atlases).
pub const MAX_TEXELS: u64 = 1 << 26;

/// One static instance's triangles in world space.
#[derive(Clone, Debug)]
pub struct InstanceGeometry {
    /// Index into the scene's instances.
    pub instance: usize,
    pub name: String,
    /// World-space corners of each triangle (index order); `None` for degenerate ones.
    pub triangles: Vec<Option<[Vec3; 3]>>,
    /// World-space (unnormalised) vertex normals per corner.
    pub normals: Vec<[Vec3; 3]>,
    /// `TEXCOORD_1` per corner, when the mesh has it.
    pub uv1: Option<Vec<[Vec2; 3]>>,
    /// Vertex indices per corner (for adjacency).
    pub corners: Vec<[u32; 3]>,
}

impl InstanceGeometry {
    /// Transforms a mesh; degenerate and non-finite triangles become `None`.
    pub fn new(instance: usize, name: &str, mesh: &MeshData, world: &Mat4) -> InstanceGeometry {
        let nm = Mat3::from_mat4(*world).inverse().transpose();
        let nm = if nm.is_finite() {
            nm
        } else {
            Mat3::from_mat4(*world)
        };
        let n = mesh.positions.len();
        let uv1 = mesh.uv1.as_ref().filter(|u| u.len() == n);
        let mut g = InstanceGeometry {
            instance,
            name: name.to_owned(),
            triangles: Vec::new(),
            normals: Vec::new(),
            uv1: uv1.map(|_| Vec::new()),
            corners: Vec::new(),
        };
        for t in mesh.indices.chunks_exact(3) {
            let idx = [t[0], t[1], t[2]];
            let ok = idx.iter().all(|&i| (i as usize) < n);
            let at = |i: u32| if ok { i as usize } else { 0 };
            let v = idx.map(|i| world.transform_point3(Vec3::from(mesh.positions[at(i)])));
            let area2 = (v[1] - v[0]).cross(v[2] - v[0]).length();
            let scale = v
                .iter()
                .map(|p| p.abs().max_element())
                .fold(0.0f32, f32::max)
                .max(1e-30);
            let good = ok && v.iter().all(|p| p.is_finite()) && area2 > 1e-10 * scale * scale;
            g.triangles.push(good.then_some(v));
            g.normals.push(idx.map(|i| {
                let nrm = mesh.normals.get(at(i)).copied().unwrap_or([0.0; 3]);
                nm * Vec3::from(nrm)
            }));
            if let (Some(out), Some(uv)) = (g.uv1.as_mut(), uv1) {
                out.push(idx.map(|i| Vec2::from(uv[at(i)])));
            }
            g.corners.push(idx);
        }
        g
    }

    pub fn area(&self) -> f64 {
        self.triangles
            .iter()
            .flatten()
            .map(|v| 0.5 * (v[1] - v[0]).cross(v[2] - v[0]).length() as f64)
            .sum()
    }
}

/// A baked instance placed in an atlas.
#[derive(Clone, Debug)]
pub struct InstanceLayout {
    pub atlas: u32,
    /// `[x, y, w, h]` in texels, padding included.
    pub rect: [u32; 4],
    pub uv_source: UvSource,
    /// Atlas-pixel position of each triangle corner (`None` for degenerate triangles).
    pub corners: Vec<Option<[Vec2; 3]>>,
    /// For `texcoord1`: atlas pixel = uv1 * scale + offset (pixels).
    pub uv_scale: Vec2,
    pub uv_offset: Vec2,
}

/// A smooth edge (same vertex normals on both sides) shared by two triangles whose
/// lightmap positions differ: two segments in atlas pixels that must show the same light.
#[derive(Clone, Copy, Debug)]
pub struct Seam {
    pub atlas: u32,
    pub a: [Vec2; 2],
    pub b: [Vec2; 2],
}

/// Every instance's placement and the atlases' sizes.
#[derive(Clone, Debug)]
pub struct Layout {
    pub atlases: Vec<(u32, u32)>,
    pub instances: Vec<InstanceLayout>,
    pub seams: Vec<Seam>,
    pub warnings: Vec<String>,
}

/// A chart before packing: corner positions in texels, relative to its own origin.
struct Chart {
    triangles: Vec<usize>,
    /// Corner positions (texel units) keyed by triangle, same order as `triangles`.
    corners: Vec<[Vec2; 3]>,
    size: Vec2,
}

/// Charts, packs and places every instance.
pub fn layout(
    geometry: &[InstanceGeometry],
    texels_per_unit: f32,
    padding: u32,
    max_atlas: u32,
) -> Result<Layout, BakeError> {
    let mut warnings = Vec::new();
    // Refuse absurd densities before anything is allocated.
    let area: f64 = geometry.iter().map(|g| g.area()).sum();
    let estimate = area * (texels_per_unit as f64).powi(2);
    if estimate > MAX_TEXELS as f64 {
        return Err(BakeError::TooManyTexels {
            texels: estimate as u64,
            limit: MAX_TEXELS,
            texels_per_unit,
        });
    }
    let pad = padding as f32;
    // One block per instance: its charts' corners (block-relative texels) and size.
    let mut blocks: Vec<Block> = Vec::new();
    for g in geometry {
        let degenerate = g.triangles.iter().filter(|t| t.is_none()).count();
        if degenerate > 0 {
            warnings.push(format!(
                "instance {} ({}): {degenerate} degenerate triangle(s) skipped",
                g.instance, g.name
            ));
        }
        let block = match &g.uv1 {
            Some(uv1) => texcoord1_block(g, uv1, texels_per_unit, pad, &mut warnings),
            None => generated_block(g, texels_per_unit, pad, &mut warnings),
        };
        if block.1.x > max_atlas as f32 || block.1.y > max_atlas as f32 {
            return Err(BakeError::ChartTooLarge {
                instance: g.instance,
                name: g.name.clone(),
                width: block.1.x as u64,
                height: block.1.y as u64,
                limit: max_atlas,
                texels_per_unit,
            });
        }
        blocks.push(block);
    }
    // Pack the instance blocks into atlases.
    let sizes: Vec<(u32, u32)> = blocks
        .iter()
        .map(|b| (b.1.x as u32, b.1.y as u32))
        .collect();
    let total: u64 = sizes.iter().map(|&(w, h)| w as u64 * h as u64).sum();
    let widest = sizes.iter().map(|s| s.0).max().unwrap_or(1);
    let side = ((total as f64 * 1.3).sqrt().ceil() as u32)
        .max(widest)
        .max(16)
        .next_power_of_two()
        .min(max_atlas)
        .max(widest);
    let placed = shelf_pack(&sizes, side, max_atlas);
    let atlas_count = placed.iter().map(|p| p.0 + 1).max().unwrap_or(0);
    let mut atlases = vec![(side, 0u32); atlas_count as usize];
    for (i, &(a, x, y)) in placed.iter().enumerate() {
        let h = &mut atlases[a as usize].1;
        *h = (*h).max(y + sizes[i].1);
        let _ = x;
    }
    for a in &mut atlases {
        a.1 = a.1.div_ceil(4) * 4;
    }
    let mut instances = Vec::new();
    let mut seams = Vec::new();
    for (i, (corners, _, source, scale, offset)) in blocks.into_iter().enumerate() {
        let (atlas, x, y) = placed[i];
        let o = Vec2::new(x as f32, y as f32);
        let corners: Vec<Option<[Vec2; 3]>> = corners
            .into_iter()
            .map(|c| c.map(|c| c.map(|p| p + o)))
            .collect();
        seams.extend(find_seams(&geometry[i], &corners, atlas));
        instances.push(InstanceLayout {
            atlas,
            rect: [x, y, sizes[i].0, sizes[i].1],
            uv_source: source,
            corners,
            uv_scale: scale,
            uv_offset: offset + o,
        });
    }
    Ok(Layout {
        atlases,
        instances,
        seams,
        warnings,
    })
}

type Block = (Vec<Option<[Vec2; 3]>>, Vec2, UvSource, Vec2, Vec2);

/// The author's `TEXCOORD_1`, scaled so its texels have about the asked world size.
fn texcoord1_block(
    g: &InstanceGeometry,
    uv1: &[[Vec2; 3]],
    tpu: f32,
    pad: f32,
    warnings: &mut Vec<String>,
) -> Block {
    let mut uv_area = 0.0f64;
    let (mut lo, mut hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
    for (t, uv) in g.triangles.iter().zip(uv1) {
        if t.is_some() {
            uv_area += 0.5 * ((uv[1] - uv[0]).perp_dot(uv[2] - uv[0])).abs() as f64;
            for p in uv {
                lo = lo.min(*p);
                hi = hi.max(*p);
            }
        }
    }
    if uv_area.partial_cmp(&1e-12) != Some(std::cmp::Ordering::Greater) || !lo.is_finite() {
        warnings.push(format!(
            "instance {} ({}): TEXCOORD_1 has no area; generating lightmap UVs instead",
            g.instance, g.name
        ));
        let mut g2 = g.clone();
        g2.uv1 = None;
        return generated_block(&g2, tpu, pad, warnings);
    }
    let s = (tpu as f64 * (g.area() / uv_area).sqrt()) as f32;
    let offset = Vec2::splat(pad + 0.5) - lo * s;
    let corners: Vec<Option<[Vec2; 3]>> = g
        .triangles
        .iter()
        .zip(uv1)
        .map(|(t, uv)| t.map(|_| uv.map(|p| p * s + offset)))
        .collect();
    let size = ((hi - lo) * s).ceil() + Vec2::splat(1.0 + 2.0 * pad);
    let overlap = overlap_fraction(&corners, size);
    if overlap > 0.0 {
        warnings.push(format!(
            "instance {} ({}): TEXCOORD_1 charts overlap on {:.2}% of their texels",
            g.instance,
            g.name,
            overlap * 100.0
        ));
    }
    (corners, size, UvSource::Texcoord1, Vec2::splat(s), offset)
}

/// Fraction of covered texel centres that more than one triangle covers.
pub fn overlap_fraction(corners: &[Option<[Vec2; 3]>], size: Vec2) -> f64 {
    let (w, h) = (size.x.max(1.0) as usize, size.y.max(1.0) as usize);
    if w * h > (MAX_TEXELS as usize) {
        return 0.0;
    }
    let mut count = vec![0u8; w * h];
    for c in corners.iter().flatten() {
        for_each_centre(c, w, h, |i| count[i] = count[i].saturating_add(1));
    }
    let covered = count.iter().filter(|&&c| c > 0).count();
    let over = count.iter().filter(|&&c| c > 1).count();
    if covered == 0 {
        0.0
    } else {
        over as f64 / covered as f64
    }
}

/// Texel centres inside a triangle, with a top-left rule so shared edges count once.
fn for_each_centre(c: &[Vec2; 3], w: usize, h: usize, mut f: impl FnMut(usize)) {
    let (mut a, mut b, cc) = (c[0].as_dvec2(), c[1].as_dvec2(), c[2].as_dvec2());
    if (b - a).perp_dot(cc - a) < 0.0 {
        std::mem::swap(&mut a, &mut b);
    }
    let v = [a, b, cc];
    let lo = v[0].min(v[1]).min(v[2]);
    let hi = v[0].max(v[1]).max(v[2]);
    let x0 = (lo.x - 0.5).ceil().max(0.0) as usize;
    let y0 = (lo.y - 0.5).ceil().max(0.0) as usize;
    let x1 = ((hi.x - 0.5).floor().max(-1.0) + 1.0).min(w as f64) as usize;
    let y1 = ((hi.y - 0.5).floor().max(-1.0) + 1.0).min(h as f64) as usize;
    for y in y0..y1 {
        for x in x0..x1 {
            let p = glam::DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
            let inside = (0..3).all(|k| {
                let (e0, e1) = (v[k], v[(k + 1) % 3]);
                let e = (e1 - e0).perp_dot(p - e0);
                let d = e1 - e0;
                // Top-left rule: points exactly on an edge belong to one side only.
                e > 0.0 || (e == 0.0 && (d.y < 0.0 || (d.y == 0.0 && d.x > 0.0)))
            });
            if inside {
                f(y * w + x);
            }
        }
    }
}

/// Planar charts over connected, similarly facing triangles, packed into a block.
fn generated_block(g: &InstanceGeometry, tpu: f32, pad: f32, warnings: &mut Vec<String>) -> Block {
    let n = g.triangles.len();
    let normal = |t: usize| -> Vec3 {
        let v = g.triangles[t].unwrap();
        (v[1] - v[0]).cross(v[2] - v[0]).normalize_or(Vec3::Y)
    };
    // Edges keyed by quantised world positions, so split vertices still connect.
    let key = |p: Vec3| -> [i64; 3] {
        let q = p * (tpu * 64.0);
        [q.x as i64, q.y as i64, q.z as i64]
    };
    let mut edges: HashMap<([i64; 3], [i64; 3]), Vec<usize>> = HashMap::new();
    for t in 0..n {
        if let Some(v) = g.triangles[t] {
            for k in 0..3 {
                let (a, b) = (key(v[k]), key(v[(k + 1) % 3]));
                let e = if a < b { (a, b) } else { (b, a) };
                edges.entry(e).or_default().push(t);
            }
        }
    }
    let non_manifold = edges.values().filter(|t| t.len() > 2).count();
    if non_manifold > 0 {
        warnings.push(format!(
            "instance {} ({}): {non_manifold} non-manifold edge(s); charts are cut there",
            g.instance, g.name
        ));
    }
    let neighbours = |t: usize| -> Vec<usize> {
        let v = g.triangles[t].unwrap();
        let mut out = Vec::new();
        for k in 0..3 {
            let (a, b) = (key(v[k]), key(v[(k + 1) % 3]));
            let e = if a < b { (a, b) } else { (b, a) };
            if let Some(ts) = edges.get(&e)
                && ts.len() == 2
            {
                out.extend(ts.iter().copied().filter(|&o| o != t));
            }
        }
        out
    };
    let mut chart_of = vec![usize::MAX; n];
    let mut charts: Vec<Chart> = Vec::new();
    for seed in 0..n {
        if g.triangles[seed].is_none() || chart_of[seed] != usize::MAX {
            continue;
        }
        let id = charts.len();
        let cn = normal(seed);
        let mut members = vec![seed];
        chart_of[seed] = id;
        let mut i = 0;
        while i < members.len() {
            for o in neighbours(members[i]) {
                if chart_of[o] == usize::MAX && normal(o).dot(cn) > CHART_COS {
                    chart_of[o] = id;
                    members.push(o);
                }
            }
            i += 1;
        }
        let (tb, bb) = basis(cn);
        let project = |p: Vec3| Vec2::new(p.dot(tb), p.dot(bb)) * tpu;
        let corners: Vec<[Vec2; 3]> = members
            .iter()
            .map(|&t| g.triangles[t].unwrap().map(project))
            .collect();
        let lo = corners
            .iter()
            .flatten()
            .fold(Vec2::splat(f32::INFINITY), |a, p| a.min(*p));
        let hi = corners
            .iter()
            .flatten()
            .fold(Vec2::splat(f32::NEG_INFINITY), |a, p| a.max(*p));
        let corners = corners
            .into_iter()
            .map(|c| c.map(|p| p - lo + Vec2::splat(pad + 0.5)))
            .collect();
        charts.push(Chart {
            triangles: members,
            corners,
            size: (hi - lo).ceil() + Vec2::splat(1.0 + 2.0 * pad),
        });
    }
    let sizes: Vec<(u32, u32)> = charts
        .iter()
        .map(|c| (c.size.x as u32, c.size.y as u32))
        .collect();
    let total: u64 = sizes.iter().map(|&(w, h)| w as u64 * h as u64).sum();
    let widest = sizes.iter().map(|s| s.0).max().unwrap_or(1);
    let width = ((total as f64 * 1.2).sqrt().ceil() as u32).max(widest);
    let placed = shelf_pack(&sizes, width, u32::MAX);
    let mut corners = vec![None; n];
    let mut size = Vec2::ZERO;
    for (c, &(_, x, y)) in charts.iter().zip(&placed) {
        let o = Vec2::new(x as f32, y as f32);
        size = size.max(o + c.size);
        for (&t, cs) in c.triangles.iter().zip(&c.corners) {
            corners[t] = Some(cs.map(|p| p + o));
        }
    }
    (
        corners,
        size.max(Vec2::ONE),
        UvSource::Generated,
        Vec2::ONE,
        Vec2::ZERO,
    )
}

/// Shelf packing: tallest first, rows of width `width`, a new bin past `max_height`.
/// Returns (bin, x, y) per rectangle, in input order. Ties keep input order, so the
/// packing is deterministic.
pub fn shelf_pack(sizes: &[(u32, u32)], width: u32, max_height: u32) -> Vec<(u32, u32, u32)> {
    let mut order: Vec<usize> = (0..sizes.len()).collect();
    order.sort_by_key(|&i| {
        (
            std::cmp::Reverse(sizes[i].1),
            std::cmp::Reverse(sizes[i].0),
            i,
        )
    });
    let mut out = vec![(0, 0, 0); sizes.len()];
    let (mut bin, mut x, mut y, mut shelf_h) = (0u32, 0u32, 0u32, 0u32);
    for i in order {
        let (w, h) = sizes[i];
        if x + w > width {
            y += shelf_h;
            x = 0;
            shelf_h = 0;
        }
        if y as u64 + h as u64 > max_height as u64 {
            bin += 1;
            x = 0;
            y = 0;
            shelf_h = 0;
        }
        out[i] = (bin, x, y);
        x += w;
        shelf_h = shelf_h.max(h);
    }
    out
}

/// Edges shared by two triangles of an instance whose lightmap corners differ.
fn find_seams(g: &InstanceGeometry, corners: &[Option<[Vec2; 3]>], atlas: u32) -> Vec<Seam> {
    let key = |p: Vec3| p.to_array().map(f32::to_bits);
    type Key = ([u32; 3], [u32; 3]);
    let mut edges: HashMap<Key, Vec<(usize, usize)>> = HashMap::new();
    for (t, v) in g.triangles.iter().enumerate() {
        if let (Some(v), Some(_)) = (v, corners[t]) {
            for k in 0..3 {
                let (a, b) = (key(v[k]), key(v[(k + 1) % 3]));
                let e = if a < b { (a, b) } else { (b, a) };
                edges.entry(e).or_default().push((t, k));
            }
        }
    }
    let mut seams = Vec::new();
    let mut keys: Vec<_> = edges.into_iter().filter(|(_, v)| v.len() == 2).collect();
    keys.sort_by_key(|(k, _)| *k);
    for (_, v) in keys {
        let (ta, ka) = v[0];
        let (tb, kb) = v[1];
        let (va, vb) = (g.triangles[ta].unwrap(), g.triangles[tb].unwrap());
        let (ca, cb) = (corners[ta].unwrap(), corners[tb].unwrap());
        let a = [ca[ka], ca[(ka + 1) % 3]];
        // Orient b's segment so its ends match a's ends in world space.
        let same = va[ka] == vb[kb];
        let b = if same {
            [cb[kb], cb[(kb + 1) % 3]]
        } else {
            [cb[(kb + 1) % 3], cb[kb]]
        };
        // Only smooth edges are seams; across a crease the light may differ.
        let (na, nb) = (g.normals[ta], g.normals[tb]);
        let nb = if same {
            [nb[kb], nb[(kb + 1) % 3]]
        } else {
            [nb[(kb + 1) % 3], nb[kb]]
        };
        let smooth = [na[ka], na[(ka + 1) % 3]]
            .iter()
            .zip(&nb)
            .all(|(x, y)| x.normalize_or_zero().dot(y.normalize_or_zero()) > 0.999);
        if !smooth {
            continue;
        }
        if (a[0] - b[0]).length() > 0.5 || (a[1] - b[1]).length() > 0.5 {
            seams.push(Seam { atlas, a, b });
        }
    }
    seams
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shelf_pack_does_not_overlap() {
        let sizes = [(5, 3), (2, 7), (4, 4), (6, 1), (3, 3)];
        let p = shelf_pack(&sizes, 8, 100);
        for i in 0..sizes.len() {
            assert!(p[i].1 + sizes[i].0 <= 8);
            for j in 0..i {
                let ov = p[i].1 < p[j].1 + sizes[j].0
                    && p[j].1 < p[i].1 + sizes[i].0
                    && p[i].2 < p[j].2 + sizes[j].1
                    && p[j].2 < p[i].2 + sizes[i].1;
                assert!(!ov, "{i} and {j} overlap");
            }
        }
    }

    #[test]
    fn overlap_fraction_sees_stacked_triangles_and_not_shared_edges() {
        let q = [
            Some([Vec2::ZERO, Vec2::new(8.0, 0.0), Vec2::new(8.0, 8.0)]),
            Some([Vec2::ZERO, Vec2::new(8.0, 8.0), Vec2::new(0.0, 8.0)]),
        ];
        assert_eq!(overlap_fraction(&q, Vec2::splat(8.0)), 0.0);
        let stacked = [q[0], q[0], q[1]];
        let f = overlap_fraction(&stacked, Vec2::splat(8.0));
        assert!((0.4..0.65).contains(&f), "{f}");
    }
}
