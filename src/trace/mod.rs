//! Ray queries against a frame's geometry: a triangle BVH over every instance, in
//! world space, with closest-hit and any-hit (shadow) queries.
//!
//! The hierarchy is `obvhs`'s compressed wide BVH (CWBVH) built with PLOC in parallel
//! on the rayon pool; the ray/triangle test is our own watertight one
//! ([`intersect`]), so rays do not slip through shared edges, and ties between equally
//! near triangles go to the lower triangle index, so hits do not depend on the
//! hierarchy's layout. Secondary rays start at [`offset_ray_origin`].

pub mod intersect;
mod offset;

pub use offset::offset_ray_origin;

use crate::frame::{FrameData, InstanceData};
use crate::math::Aabb;
use crate::scene::Assets;
use glam::{Mat3, Vec2, Vec3};
use glam_bvh::Vec3A;
use intersect::{RayShear, TriangleHit, geometric_normal, interpolate_position};
use obvhs::cwbvh::CwBvh;
use rayon::prelude::*;
use std::time::{Duration, Instant};

/// A ray `origin + t * dir` for `t_min < t <= t_max`. `dir` need not be unit length;
/// `t` is measured in multiples of it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub origin: Vec3,
    pub dir: Vec3,
    pub t_min: f32,
    pub t_max: f32,
}

impl Ray {
    pub fn new(origin: Vec3, dir: Vec3) -> Ray {
        Ray {
            origin,
            dir,
            t_min: 0.0,
            t_max: f32::INFINITY,
        }
    }

    pub fn with_t_max(mut self, t_max: f32) -> Ray {
        self.t_max = t_max;
        self
    }
}

/// The closest hit of a ray: its distance, the triangle (an index into the scene's
/// triangle list) and the barycentric weights of the triangle's second and third vertex
/// (double precision, so hit points on large triangles keep their accuracy).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    pub triangle: u32,
    pub b1: f64,
    pub b2: f64,
}

/// What shading needs at a hit point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceHit {
    /// From the barycentric coordinates, not `origin + t * dir`.
    pub position: Vec3,
    /// Unit geometric normal on the side the ray came from.
    pub geometric_normal: Vec3,
    /// Unit interpolated vertex normal, negated when the ray hit the triangle's back
    /// (as the G-buffer pass does for back faces).
    pub shading_normal: Vec3,
    pub uv: Vec2,
    /// Material id as the instance gives it (not clamped to the material table).
    pub material: u32,
    /// Index into the frame's instances.
    pub instance: u32,
    /// The triangle's number within its mesh (its index triple), degenerate ones counted.
    pub primitive: u32,
    /// Whether the ray hit the side the triangle's winding (counter-clockwise) faces.
    pub front_face: bool,
}

/// Per-triangle data a hit needs, kept apart from the positions traversal reads.
#[derive(Clone, Copy, Debug)]
struct Attributes {
    /// World-space normals before normalisation (the GPU interpolates them so too).
    normals: [Vec3; 3],
    uvs: [Vec2; 3],
    material: u32,
    instance: u32,
    primitive: u32,
}

/// A triangle BVH over a frame's instances.
pub struct TraceScene {
    /// `None` when the scene has no (non-degenerate) triangles.
    bvh: Option<CwBvh>,
    /// World-space vertices, in BVH leaf order.
    positions: Vec<[Vec3; 3]>,
    attributes: Vec<Attributes>,
    bounds: Aabb,
    build_time: Duration,
}

impl std::fmt::Debug for TraceScene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TraceScene")
            .field("triangles", &self.positions.len())
            .field("bounds", &self.bounds)
            .field("build_time", &self.build_time)
            .finish()
    }
}

impl TraceScene {
    /// Every instance of the frame (visible or not: off-screen geometry casts shadows).
    pub fn build(frame: &FrameData) -> TraceScene {
        TraceScene::from_instances(&frame.assets, &frame.instances)
    }

    /// Transforms every instance's triangles to world space (in parallel) and builds the
    /// hierarchy over them. Triangles with out-of-range indices, non-finite vertices or
    /// zero area are left out.
    pub fn from_instances(assets: &Assets, instances: &[InstanceData]) -> TraceScene {
        let start = Instant::now();
        let per_instance: Vec<Vec<([Vec3; 3], Attributes)>> = instances
            .par_iter()
            .enumerate()
            .map(|(i, inst)| instance_triangles(assets, inst, i as u32))
            .collect();
        let (positions, attributes): (Vec<[Vec3; 3]>, Vec<Attributes>) =
            per_instance.into_iter().flatten().unzip();
        let bounds = Aabb::from_points(positions.iter().flatten().copied());
        if positions.is_empty() {
            return TraceScene {
                bvh: None,
                positions,
                attributes,
                bounds,
                build_time: start.elapsed(),
            };
        }
        let tris: Vec<obvhs::triangle::Triangle> = positions
            .par_iter()
            .map(|v| obvhs::triangle::Triangle {
                v0: vec3a(v[0]),
                v1: vec3a(v[1]),
                v2: vec3a(v[2]),
            })
            .collect();
        let bvh = obvhs::cwbvh::builder::build_cwbvh_from_tris(
            &tris,
            obvhs::BvhBuildParams::fast_build(),
            &mut Duration::default(),
        );
        // Lay the triangles out in leaf order so a leaf's index addresses them directly.
        let order = &bvh.primitive_indices;
        let positions = order.iter().map(|&i| positions[i as usize]).collect();
        let attributes = order.iter().map(|&i| attributes[i as usize]).collect();
        TraceScene {
            bvh: Some(bvh),
            positions,
            attributes,
            bounds,
            build_time: start.elapsed(),
        }
    }

    pub fn triangle_count(&self) -> usize {
        self.positions.len()
    }

    /// World-space bounds of all triangles.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// Wall time of [`Self::from_instances`], transformation included.
    pub fn build_time(&self) -> Duration {
        self.build_time
    }

    /// World-space vertices of a triangle.
    pub fn triangle(&self, triangle: u32) -> [Vec3; 3] {
        self.positions[triangle as usize]
    }

    /// The closest hit along the ray. Of equally near triangles the lowest index wins.
    pub fn intersect(&self, ray: &Ray) -> Option<Hit> {
        let bvh = self.bvh.as_ref()?;
        if !ray_is_valid(ray) {
            return None;
        }
        let shear = RayShear::new(ray.origin, ray.dir);
        let mut best: Option<Hit> = None;
        let mut dummy = obvhs::ray::RayHit::none();
        bvh.ray_traverse(obvhs_ray(ray), &mut dummy, |r, id| {
            let Some(TriangleHit { t, b1, b2 }) =
                shear.intersect(&self.positions[id], r.tmin, r.tmax)
            else {
                return f32::INFINITY;
            };
            let id = id as u32;
            match best {
                Some(b) if t > b.t || (t == b.t && id >= b.triangle) => f32::INFINITY,
                _ => {
                    best = Some(Hit {
                        t,
                        triangle: id,
                        b1,
                        b2,
                    });
                    t
                }
            }
        });
        best
    }

    /// Whether anything lies along the ray within `(t_min, t_max]`.
    pub fn occluded(&self, ray: &Ray) -> bool {
        let Some(bvh) = self.bvh.as_ref() else {
            return false;
        };
        if !ray_is_valid(ray) {
            return false;
        }
        let shear = RayShear::new(ray.origin, ray.dir);
        !bvh.ray_traverse_miss(obvhs_ray(ray), |r, id| {
            match shear.intersect(&self.positions[id], r.tmin, r.tmax) {
                Some(h) => h.t,
                None => f32::INFINITY,
            }
        })
    }

    /// Position, normals, UV and material at a hit of `ray`.
    pub fn surface(&self, ray: &Ray, hit: &Hit) -> SurfaceHit {
        let v = &self.positions[hit.triangle as usize];
        let a = &self.attributes[hit.triangle as usize];
        let position = interpolate_position(v, hit.b1, hit.b2);
        let (b1, b2) = (hit.b1 as f32, hit.b2 as f32);
        let b0 = 1.0 - b1 - b2;
        let ng = geometric_normal(v).normalize_or(Vec3::Y);
        let front_face = ng.dot(ray.dir) < 0.0;
        let ng = if front_face { ng } else { -ng };
        let interpolated = b0 * a.normals[0] + b1 * a.normals[1] + b2 * a.normals[2];
        let shading_normal = match interpolated.try_normalize() {
            Some(n) if front_face => n,
            Some(n) => -n,
            None => ng,
        };
        SurfaceHit {
            position,
            geometric_normal: ng,
            shading_normal,
            uv: b0 * a.uvs[0] + b1 * a.uvs[1] + b2 * a.uvs[2],
            material: a.material,
            instance: a.instance,
            primitive: a.primitive,
            front_face,
        }
    }
}

fn vec3a(v: Vec3) -> Vec3A {
    Vec3A::new(v.x, v.y, v.z)
}

fn obvhs_ray(ray: &Ray) -> obvhs::ray::Ray {
    obvhs::ray::Ray::new(vec3a(ray.origin), vec3a(ray.dir), ray.t_min, ray.t_max)
}

fn ray_is_valid(ray: &Ray) -> bool {
    ray.origin.is_finite()
        && ray.dir.is_finite()
        && ray.dir != Vec3::ZERO
        && !ray.t_min.is_nan()
        && !ray.t_max.is_nan()
        && ray.t_max > ray.t_min
}

fn instance_triangles(
    assets: &Assets,
    inst: &InstanceData,
    instance: u32,
) -> Vec<([Vec3; 3], Attributes)> {
    let Some(mesh) = assets.meshes.get(inst.mesh.0 as usize) else {
        return Vec::new();
    };
    let normal_from_object = Mat3::from_mat4(inst.world).inverse().transpose();
    let normal_from_object = if normal_from_object.is_finite() {
        normal_from_object
    } else {
        Mat3::from_mat4(inst.world)
    };
    let n = mesh.positions.len();
    let mut out = Vec::with_capacity(mesh.indices.len() / 3);
    for (primitive, idx) in mesh.indices.chunks_exact(3).enumerate() {
        let idx = [idx[0] as usize, idx[1] as usize, idx[2] as usize];
        if idx.iter().any(|&i| i >= n) {
            continue;
        }
        let v = idx.map(|i| inst.world.transform_point3(Vec3::from(mesh.positions[i])));
        if !v.iter().all(|p| p.is_finite()) || geometric_normal(&v) == Vec3::ZERO {
            continue;
        }
        let normals = idx.map(|i| {
            let nrm = mesh.normals.get(i).copied().unwrap_or([0.0, 1.0, 0.0]);
            normal_from_object * Vec3::from(nrm)
        });
        let uvs = idx.map(|i| Vec2::from(mesh.uvs.get(i).copied().unwrap_or([0.0; 2])));
        out.push((
            v,
            Attributes {
                normals,
                uvs,
                material: inst.material.0,
                instance,
                primitive: primitive as u32,
            },
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{MaterialId, MeshData, MeshId};
    use glam::Mat4;

    fn quad_scene(worlds: &[Mat4]) -> (Assets, Vec<InstanceData>) {
        let mut assets = Assets::default();
        let mesh = assets.add_mesh(MeshData::new(
            "quad",
            vec![
                [-1.0, 0.0, -1.0],
                [1.0, 0.0, -1.0],
                [1.0, 0.0, 1.0],
                [-1.0, 0.0, 1.0],
            ],
            Some(vec![[0.0, 1.0, 0.0]; 4]),
            Some(vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]),
            vec![0, 2, 1, 0, 3, 2],
        ));
        let inst = worlds
            .iter()
            .map(|w| InstanceData::new(&assets, mesh, MaterialId(0), *w))
            .collect();
        (assets, inst)
    }

    #[test]
    fn closest_hit_picks_the_nearer_of_two_planes_and_interpolates() {
        let (assets, inst) = quad_scene(&[
            Mat4::from_translation(Vec3::new(0.0, 1.0, 0.0)),
            Mat4::from_translation(Vec3::new(0.0, 3.0, 0.0)),
        ]);
        let s = TraceScene::from_instances(&assets, &inst);
        assert_eq!(s.triangle_count(), 4);
        let ray = Ray::new(Vec3::new(0.5, 10.0, 0.25), Vec3::NEG_Y);
        let hit = s.intersect(&ray).unwrap();
        assert!((hit.t - 7.0).abs() < 1e-5);
        let surf = s.surface(&ray, &hit);
        assert_eq!(surf.instance, 1);
        assert!(surf.front_face);
        assert!((surf.position - Vec3::new(0.5, 3.0, 0.25)).length() < 1e-5);
        assert!((surf.uv - Vec2::new(0.75, 0.625)).length() < 1e-5);
        assert!((surf.shading_normal - Vec3::Y).length() < 1e-6);
        // From below: the back face, normals flipped towards the ray.
        let up = Ray::new(Vec3::new(0.5, -1.0, 0.25), Vec3::Y);
        let hit = s.intersect(&up).unwrap();
        let surf = s.surface(&up, &hit);
        assert_eq!(surf.instance, 0);
        assert!(!surf.front_face);
        assert!((surf.shading_normal + Vec3::Y).length() < 1e-6);
        assert!((surf.geometric_normal + Vec3::Y).length() < 1e-6);
        // Shadow queries respect t_max.
        assert!(s.occluded(&up));
        assert!(!s.occluded(&up.with_t_max(1.9)));
        assert!(
            s.intersect(&Ray::new(Vec3::new(5.0, 10.0, 0.0), Vec3::NEG_Y))
                .is_none()
        );
    }

    #[test]
    fn offset_rays_do_not_rehit_their_surface_at_any_scale() {
        for scale in [1e-3f32, 1.0, 1e3, 1e5] {
            let world = Mat4::from_scale_rotation_translation(
                Vec3::splat(scale),
                glam::Quat::from_rotation_x(0.3) * glam::Quat::from_rotation_z(0.2),
                Vec3::new(0.37, 0.1, -0.2) * scale,
            );
            let (assets, inst) = quad_scene(&[world]);
            let s = TraceScene::from_instances(&assets, &inst);
            let mut bad = 0;
            for i in 0..2000 {
                let x = (i % 50) as f32 / 50.0 * 1.8 - 0.9;
                let z = (i / 50) as f32 / 40.0 * 1.8 - 0.9;
                let target = world.transform_point3(Vec3::new(x, 0.0, z));
                let eye = world.transform_point3(Vec3::new(0.1, 2.0, 0.3));
                let ray = Ray::new(eye, (target - eye).normalize());
                let Some(hit) = s.intersect(&ray) else {
                    bad += 1;
                    continue;
                };
                let surf = s.surface(&ray, &hit);
                let o = offset_ray_origin(surf.position, surf.geometric_normal);
                // Grazing directions on the leaving side must escape.
                let t = surf.geometric_normal.any_orthonormal_vector();
                for d in [
                    surf.geometric_normal,
                    (t + 1e-3 * surf.geometric_normal).normalize(),
                ] {
                    if s.occluded(&Ray::new(o, d)) {
                        bad += 1;
                    }
                }
            }
            assert_eq!(bad, 0, "scale {scale}: {bad} self-intersections");
        }
    }

    #[test]
    fn rays_leaving_huge_triangles_near_the_origin_escape() {
        // Vertices at 1e4 and hit points near the origin: the hit point is exact but the
        // intersection's rounding grows with the vertices; the distance bound absorbs it.
        let mut rng = 12345u32;
        let mut next = || {
            rng = rng.wrapping_mul(1664525).wrapping_add(1013904223);
            rng as f32 / u32::MAX as f32
        };
        let rotations = [
            glam::Quat::IDENTITY,
            glam::Quat::from_rotation_z(std::f32::consts::FRAC_PI_2),
            glam::Quat::from_rotation_x(0.7) * glam::Quat::from_rotation_z(0.4),
        ];
        for rot in rotations {
            let world = Mat4::from_scale_rotation_translation(Vec3::splat(1.0e4), rot, Vec3::ZERO);
            let (assets, inst) = quad_scene(&[world]);
            let s = TraceScene::from_instances(&assets, &inst);
            let mut bad = 0;
            for _ in 0..20000 {
                let local = Vec3::new(next() * 4.0 - 2.0, 0.0, next() * 4.0 - 2.0);
                let eye = Vec3::new(next() * 6.0 - 3.0, 0.5 + next() * 3.0, next() * 6.0 - 3.0);
                let (target, eye) = (rot * local, rot * eye);
                let ray = Ray::new(eye, (target - eye).normalize());
                let hit = s.intersect(&ray).unwrap();
                let surf = s.surface(&ray, &hit);
                let o = offset_ray_origin(surf.position, surf.geometric_normal);
                let up = Vec3::new(next() - 0.5, 0.002 + next(), next() - 0.5).normalize();
                bad += s.occluded(&Ray::new(o, rot * up)) as usize;
            }
            assert_eq!(bad, 0, "{rot}: {bad} self-intersections");
        }
    }

    #[test]
    fn empty_scene_and_bad_rays_hit_nothing() {
        let s = TraceScene::from_instances(&Assets::default(), &[]);
        assert!(s.intersect(&Ray::new(Vec3::ZERO, Vec3::X)).is_none());
        let (assets, inst) = quad_scene(&[Mat4::IDENTITY]);
        let s = TraceScene::from_instances(&assets, &inst);
        assert!(s.intersect(&Ray::new(Vec3::Y, Vec3::ZERO)).is_none());
        assert!(s.intersect(&Ray::new(Vec3::NAN, Vec3::NEG_Y)).is_none());
        assert!(!s.occluded(&Ray::new(Vec3::Y, Vec3::splat(f32::NAN))));
        let _ = MeshId(0);
    }
}
