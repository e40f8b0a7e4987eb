//! Texels in lightmap space: each triangle is rasterised with conservative coverage
//! (every texel whose square it touches), and each covered texel gets one world
//! position and normal — at its centre when a triangle contains the centre, else at the
//! nearest point of the nearest touching triangle, so edge texels sample the surface
//! itself and never the void beside it.

use super::uv::{InstanceGeometry, Layout};
use glam::{DVec2, Vec2, Vec3};

/// One covered texel's sample point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Texel {
    pub atlas: u32,
    pub x: u32,
    pub y: u32,
    pub position: Vec3,
    /// Unit interpolated vertex normal (the side that is lit).
    pub normal: Vec3,
    /// Unit geometric normal, flipped to the side of `normal`.
    pub geometric_normal: Vec3,
    /// Index into the layout's (and geometry's) instances.
    pub instance: u32,
    pub primitive: u32,
}

#[derive(Clone, Copy)]
struct Candidate {
    dist: f64,
    instance: u32,
    primitive: u32,
    bary: [f64; 3],
}

/// All covered texels, atlas by atlas, row by row (the order seeds and tiles use).
pub fn rasterize(geometry: &[InstanceGeometry], layout: &Layout) -> Vec<Texel> {
    let mut out = Vec::new();
    for (a, &(w, h)) in layout.atlases.iter().enumerate() {
        let mut grid: Vec<Option<Candidate>> = vec![None; w as usize * h as usize];
        for (i, (g, l)) in geometry.iter().zip(&layout.instances).enumerate() {
            if l.atlas as usize != a {
                continue;
            }
            for (p, c) in l.corners.iter().enumerate() {
                if let Some(c) = c {
                    cover(c, w, h, |idx, dist, bary| {
                        let cand = Candidate {
                            dist,
                            instance: i as u32,
                            primitive: p as u32,
                            bary,
                        };
                        let slot = &mut grid[idx];
                        let better = match slot {
                            None => true,
                            Some(o) => {
                                (dist, cand.instance, cand.primitive)
                                    < (o.dist, o.instance, o.primitive)
                            }
                        };
                        if better {
                            *slot = Some(cand);
                        }
                    });
                }
            }
            let _ = g;
        }
        for (idx, c) in grid.iter().enumerate() {
            let Some(c) = c else { continue };
            let g = &geometry[c.instance as usize];
            let v = g.triangles[c.primitive as usize].unwrap();
            let n = g.normals[c.primitive as usize];
            let b = c.bary;
            let position =
                (v[0].as_dvec3() * b[0] + v[1].as_dvec3() * b[1] + v[2].as_dvec3() * b[2])
                    .as_vec3();
            let ng = (v[1] - v[0]).cross(v[2] - v[0]).normalize_or(Vec3::Y);
            let interp = n[0] * b[0] as f32 + n[1] * b[1] as f32 + n[2] * b[2] as f32;
            let normal = interp.try_normalize().unwrap_or(ng);
            let geometric_normal = if ng.dot(normal) < 0.0 { -ng } else { ng };
            out.push(Texel {
                atlas: a as u32,
                x: (idx % w as usize) as u32,
                y: (idx / w as usize) as u32,
                position,
                normal,
                geometric_normal,
                instance: c.instance,
                primitive: c.primitive,
            });
        }
    }
    out
}

/// Calls `f(texel index, distance from centre to triangle, barycentrics)` for every
/// texel whose square overlaps the triangle (atlas pixel units).
fn cover(c: &[Vec2; 3], w: u32, h: u32, mut f: impl FnMut(usize, f64, [f64; 3])) {
    let v = c.map(|p| p.as_dvec2());
    let lo = v[0].min(v[1]).min(v[2]);
    let hi = v[0].max(v[1]).max(v[2]);
    let x0 = lo.x.floor().max(0.0) as u32;
    let y0 = lo.y.floor().max(0.0) as u32;
    let x1 = (hi.x.ceil().max(0.0) as u32).min(w);
    let y1 = (hi.y.ceil().max(0.0) as u32).min(h);
    let area = (v[1] - v[0]).perp_dot(v[2] - v[0]);
    if area.abs() < 1e-12 {
        return;
    }
    for y in y0..y1 {
        for x in x0..x1 {
            let (bx, by) = (x as f64, y as f64);
            if !overlaps(&v, bx, by) {
                continue;
            }
            let p = DVec2::new(bx + 0.5, by + 0.5);
            let (dist, bary) = closest(&v, area, p);
            f((y * w + x) as usize, dist, bary);
        }
    }
}

/// Separating-axis test of a triangle against the unit square at (bx, by), requiring a
/// positive-area overlap.
fn overlaps(v: &[DVec2; 3], bx: f64, by: f64) -> bool {
    const EPS: f64 = 1e-9;
    let lo = v[0].min(v[1]).min(v[2]);
    let hi = v[0].max(v[1]).max(v[2]);
    if hi.x <= bx + EPS || lo.x >= bx + 1.0 - EPS || hi.y <= by + EPS || lo.y >= by + 1.0 - EPS {
        return false;
    }
    let square = [
        DVec2::new(bx, by),
        DVec2::new(bx + 1.0, by),
        DVec2::new(bx + 1.0, by + 1.0),
        DVec2::new(bx, by + 1.0),
    ];
    for k in 0..3 {
        let e = v[(k + 1) % 3] - v[k];
        let axis = DVec2::new(-e.y, e.x);
        let third = axis.dot(v[(k + 2) % 3] - v[k]);
        let s = third.signum();
        // All square corners strictly outside the edge on the side away from the triangle.
        let max_in = square
            .iter()
            .map(|q| s * axis.dot(*q - v[k]))
            .fold(f64::NEG_INFINITY, f64::max);
        if max_in <= EPS * axis.length() {
            return false;
        }
    }
    true
}

/// Distance from `p` to the triangle and the barycentrics of the nearest point.
fn closest(v: &[DVec2; 3], area: f64, p: DVec2) -> (f64, [f64; 3]) {
    let bary = |q: DVec2| {
        let b1 = (q - v[0]).perp_dot(v[2] - v[0]) / area;
        let b2 = (v[1] - v[0]).perp_dot(q - v[0]) / area;
        [1.0 - b1 - b2, b1, b2]
    };
    let b = bary(p);
    if b.iter().all(|&c| c >= 0.0) {
        return (0.0, b);
    }
    let mut best = (f64::INFINITY, DVec2::ZERO);
    for k in 0..3 {
        let (a, c) = (v[k], v[(k + 1) % 3]);
        let d = c - a;
        let t = ((p - a).dot(d) / d.length_squared()).clamp(0.0, 1.0);
        let q = a + d * t;
        let dist = (p - q).length();
        if dist < best.0 {
            best = (dist, q);
        }
    }
    let b = bary(best.1).map(|c| c.clamp(0.0, 1.0));
    let s = b[0] + b[1] + b[2];
    (best.0, b.map(|c| c / s))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conservative_cover_includes_edge_texels_and_clamps_points() {
        let tri = [
            Vec2::new(1.3, 1.2),
            Vec2::new(6.7, 1.6),
            Vec2::new(1.4, 6.1),
        ];
        let mut hits = Vec::new();
        cover(&tri, 10, 10, |i, d, b| hits.push((i, d, b)));
        // Texel (1,1) holds the corner with its centre inside; (6,1) holds the tip with
        // its centre below the bottom edge.
        assert!(hits.iter().any(|h| h.0 == 11 && h.1 == 0.0));
        assert!(hits.iter().any(|h| h.0 == 16 && h.1 > 0.0));
        assert!(hits.iter().any(|h| h.0 == 33 && h.1 == 0.0));
        assert!(!hits.iter().any(|h| h.0 == 0 || h.0 == 77 || h.0 == 55));
        for (_, d, b) in &hits {
            assert!(*d < 0.75, "{d}");
            assert!(b.iter().all(|c| (0.0..=1.0).contains(c)));
        }
        // Diagonal-edge texel whose centre is outside: positive distance.
        assert!(hits.iter().any(|h| h.1 > 0.0));
    }
}
