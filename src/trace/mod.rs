//! Ray queries against a frame's geometry: a triangle BVH over every instance, in
//! world space, with closest-hit and any-hit (shadow) queries.
//!
//! The hierarchy is `obvhs`'s compressed wide BVH (CWBVH) built with PLOC in parallel
//! on the rayon pool; the ray/triangle test is our own watertight one
//! ([`intersect`]), so rays do not slip through shared edges, and ties between equally
//! near triangles go to the lower triangle index, so hits do not depend on the
//! hierarchy's layout. Secondary rays start at [`offset_ray_origin`].
//!
//! Plain queries ([`TraceScene::intersect`], [`TraceScene::occluded`]) see every
//! triangle from both sides. The `_with` variants take a [`HitFilter`]: an any-hit test
//! that lets rays through cut-out texels of alpha-tested materials and, for camera rays,
//! through the back faces of single-sided ones (which the GPU culls). Triangles of
//! opaque materials never reach the filter's callback.

pub mod intersect;
mod offset;

pub use offset::offset_ray_origin;

use crate::frame::{FrameData, InstanceData};
use crate::math::Aabb;
use crate::scene::Assets;
use glam::{Mat3, Vec2, Vec3, Vec4};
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
    /// Whether the ray hit the front: the side the triangle's counter-clockwise winding
    /// faces in object space (the side its normals face, mirrored instances included).
    pub front_face: bool,
    /// `TEXCOORD_1`, or zero when the mesh has none.
    pub uv1: Vec2,
    /// Interpolated world-space vertex normal, not flipped for back faces (what
    /// [`crate::scene::texture::evaluate`] takes). Zero when it vanishes.
    pub normal: Vec3,
    /// Interpolated world-space tangent, `w` the bitangent sign in world space (the
    /// mesh's `w` times the sign of the instance's determinant), when the mesh has
    /// tangents. Not flipped for back faces.
    pub tangent: Option<Vec4>,
}

/// Which hits a ray query takes: see the module docs.
#[derive(Clone, Copy, Default)]
pub struct HitFilter<'a> {
    /// Pass through back faces of single-sided materials (camera rays).
    pub cull_back_faces: bool,
    /// Asked about candidate hits on triangles of alpha-tested materials (see
    /// [`MaterialFlags`]).
    pub cut_out: Option<&'a dyn CutOut>,
}

/// The alpha test of a [`HitFilter`].
pub trait CutOut: Sync {
    /// `true` when the point is cut out and the ray goes on.
    fn is_cut_out(&self, hit: &SurfaceHit) -> bool;
}

impl<F: Fn(&SurfaceHit) -> bool + Sync> CutOut for F {
    fn is_cut_out(&self, hit: &SurfaceHit) -> bool {
        self(hit)
    }
}

impl HitFilter<'_> {
    fn is_trivial(&self) -> bool {
        !self.cull_back_faces && self.cut_out.is_none()
    }
}

/// Per-triangle flags of [`Attributes`].
const ALPHA_TESTED: u8 = 1;
const SINGLE_SIDED: u8 = 2;
/// The instance's determinant is negative: its world-space winding is reversed.
const MIRRORED: u8 = 4;
const NO_EXTRA: u32 = u32::MAX;

/// What a material tells the tracer about its triangles.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MaterialFlags {
    /// Hits go through the filter's `cut_out` test.
    pub alpha_tested: bool,
    /// Camera rays pass through the back face.
    pub single_sided: bool,
}

impl MaterialFlags {
    /// From the material table: alpha-tested when the material has an alpha cutoff or
    /// blends (the filter decides whether the ray stops there),
    /// single-sided unless double-sided. Out-of-range ids use the last material (as
    /// the GPU clamps them); an empty table means opaque and single-sided.
    pub fn of(assets: &Assets, material: u32) -> MaterialFlags {
        match assets
            .materials
            .get(material as usize)
            .or(assets.materials.last())
        {
            Some(m) => MaterialFlags {
                alpha_tested: m.alpha_cutoff().is_some() || m.is_blended(),
                single_sided: !m.double_sided,
            },
            None => MaterialFlags {
                alpha_tested: false,
                single_sided: true,
            },
        }
    }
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
    flags: u8,
    /// Index into [`TraceScene::extras`], or [`NO_EXTRA`].
    extra: u32,
}

/// One world-space triangle as an instance contributes it.
type Triangle = ([Vec3; 3], Attributes, Option<Extra>);

/// Per-triangle data only some meshes have, kept out of [`Attributes`].
#[derive(Clone, Copy, Debug)]
struct Extra {
    uv1: [Vec2; 3],
    /// World-space xyz, w the world-space bitangent sign.
    tangents: Option<[Vec4; 3]>,
}

/// A triangle BVH over a frame's instances.
pub struct TraceScene {
    /// `None` when the scene has no (non-degenerate) triangles.
    bvh: Option<CwBvh>,
    /// World-space vertices, in BVH leaf order.
    positions: Vec<[Vec3; 3]>,
    attributes: Vec<Attributes>,
    extras: Vec<Extra>,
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
    /// Material flags come from [`MaterialFlags::of`].
    pub fn from_instances(assets: &Assets, instances: &[InstanceData]) -> TraceScene {
        TraceScene::from_instances_with(assets, instances, |m| MaterialFlags::of(assets, m))
    }

    /// [`Self::from_instances`] with the material flags given per material id.
    pub fn from_instances_with(
        assets: &Assets,
        instances: &[InstanceData],
        flags: impl Fn(u32) -> MaterialFlags + Sync,
    ) -> TraceScene {
        let start = Instant::now();
        let per_instance: Vec<Vec<Triangle>> = instances
            .par_iter()
            .enumerate()
            .map(|(i, inst)| instance_triangles(assets, inst, i as u32, flags(inst.material.0)))
            .collect();
        let mut positions = Vec::new();
        let mut attributes = Vec::new();
        let mut extras = Vec::new();
        for (v, mut a, e) in per_instance.into_iter().flatten() {
            if let Some(e) = e {
                a.extra = extras.len() as u32;
                extras.push(e);
            }
            positions.push(v);
            attributes.push(a);
        }
        let bounds = Aabb::from_points(positions.iter().flatten().copied());
        if positions.is_empty() {
            return TraceScene {
                bvh: None,
                positions,
                attributes,
                extras,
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
            extras,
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
        self.intersect_with(ray, &HitFilter::default())
    }

    /// The closest hit the filter accepts.
    pub fn intersect_with(&self, ray: &Ray, filter: &HitFilter) -> Option<Hit> {
        let bvh = self.bvh.as_ref()?;
        if !ray_is_valid(ray) {
            return None;
        }
        let shear = RayShear::new(ray.origin, ray.dir);
        let trivial = filter.is_trivial();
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
                    let hit = Hit {
                        t,
                        triangle: id,
                        b1,
                        b2,
                    };
                    if !trivial && !self.accepts(ray, &hit, filter) {
                        return f32::INFINITY;
                    }
                    best = Some(hit);
                    t
                }
            }
        });
        best
    }

    /// Whether anything lies along the ray within `(t_min, t_max]`.
    pub fn occluded(&self, ray: &Ray) -> bool {
        self.occluded_with(ray, &HitFilter::default())
    }

    /// Whether anything the filter accepts lies along the ray within `(t_min, t_max]`.
    pub fn occluded_with(&self, ray: &Ray, filter: &HitFilter) -> bool {
        let Some(bvh) = self.bvh.as_ref() else {
            return false;
        };
        if !ray_is_valid(ray) {
            return false;
        }
        let shear = RayShear::new(ray.origin, ray.dir);
        let trivial = filter.is_trivial();
        !bvh.ray_traverse_miss(obvhs_ray(ray), |r, id| {
            match shear.intersect(&self.positions[id], r.tmin, r.tmax) {
                Some(h) if trivial => h.t,
                Some(h) => {
                    let hit = Hit {
                        t: h.t,
                        triangle: id as u32,
                        b1: h.b1,
                        b2: h.b2,
                    };
                    if self.accepts(ray, &hit, filter) {
                        h.t
                    } else {
                        f32::INFINITY
                    }
                }
                None => f32::INFINITY,
            }
        })
    }

    /// The any-hit test: opaque, two-sided-visible triangles pass without computing
    /// anything.
    fn accepts(&self, ray: &Ray, hit: &Hit, filter: &HitFilter) -> bool {
        let flags = self.attributes[hit.triangle as usize].flags;
        if filter.cull_back_faces
            && flags & SINGLE_SIDED != 0
            && !self.is_front(hit.triangle, ray.dir)
        {
            return false;
        }
        match filter.cut_out {
            Some(cut) if flags & ALPHA_TESTED != 0 => !cut.is_cut_out(&self.surface(ray, hit)),
            _ => true,
        }
    }

    fn is_front(&self, triangle: u32, dir: Vec3) -> bool {
        let ng = geometric_normal(&self.positions[triangle as usize]);
        let mirrored = self.attributes[triangle as usize].flags & MIRRORED != 0;
        (ng.dot(dir) < 0.0) != mirrored
    }

    /// Position, normals, UV and material at a hit of `ray`.
    pub fn surface(&self, ray: &Ray, hit: &Hit) -> SurfaceHit {
        let v = &self.positions[hit.triangle as usize];
        let a = &self.attributes[hit.triangle as usize];
        let position = interpolate_position(v, hit.b1, hit.b2);
        let (b1, b2) = (hit.b1 as f32, hit.b2 as f32);
        let b0 = 1.0 - b1 - b2;
        let ng = geometric_normal(v).normalize_or(Vec3::Y);
        let toward = ng.dot(ray.dir) < 0.0;
        let front_face = toward != (a.flags & MIRRORED != 0);
        let ng = if toward { ng } else { -ng };
        let interpolated = b0 * a.normals[0] + b1 * a.normals[1] + b2 * a.normals[2];
        let normal = interpolated.try_normalize();
        let shading_normal = match normal {
            Some(n) if front_face => n,
            Some(n) => -n,
            None => ng,
        };
        let extra = self.extras.get(a.extra as usize);
        let lerp2 = |x: &[Vec2; 3]| b0 * x[0] + b1 * x[1] + b2 * x[2];
        let tangent = extra.and_then(|e| e.tangents).map(|t| {
            let xyz = b0 * t[0].truncate() + b1 * t[1].truncate() + b2 * t[2].truncate();
            let w = b0 * t[0].w + b1 * t[1].w + b2 * t[2].w;
            xyz.extend(if w < 0.0 { -1.0 } else { 1.0 })
        });
        SurfaceHit {
            position,
            geometric_normal: ng,
            shading_normal,
            uv: lerp2(&a.uvs),
            material: a.material,
            instance: a.instance,
            primitive: a.primitive,
            front_face,
            uv1: extra.map_or(Vec2::ZERO, |e| lerp2(&e.uv1)),
            normal: normal.unwrap_or(Vec3::ZERO),
            tangent,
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
    material: MaterialFlags,
) -> Vec<Triangle> {
    let Some(mesh) = assets.meshes.get(inst.mesh.0 as usize) else {
        return Vec::new();
    };
    let tangent_from_object = Mat3::from_mat4(inst.world);
    let mirrored = tangent_from_object.determinant() < 0.0;
    let flags = if material.alpha_tested {
        ALPHA_TESTED
    } else {
        0
    } | if material.single_sided {
        SINGLE_SIDED
    } else {
        0
    } | if mirrored { MIRRORED } else { 0 };
    let w_sign = if mirrored { -1.0 } else { 1.0 };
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
        let tangents = mesh.tangents.as_ref().map(|t| {
            idx.map(|i| {
                let t = Vec4::from(t.get(i).copied().unwrap_or([0.0; 4]));
                (tangent_from_object * t.truncate()).extend(t.w * w_sign)
            })
        });
        let extra = (mesh.uv1.is_some() || tangents.is_some()).then(|| Extra {
            uv1: idx.map(|i| {
                let uv1 = mesh.uv1.as_ref().and_then(|u| u.get(i));
                Vec2::from(uv1.copied().unwrap_or([0.0; 2]))
            }),
            tangents,
        });
        out.push((
            v,
            Attributes {
                normals,
                uvs,
                material: inst.material.0,
                instance,
                primitive: primitive as u32,
                flags,
                extra: NO_EXTRA,
            },
            extra,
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
    fn filters_cut_out_and_cull_and_opaque_triangles_skip_them() {
        use crate::scene::{AlphaMode, Material};
        let (mut assets, mut inst) = quad_scene(&[
            Mat4::from_translation(Vec3::new(0.0, 1.0, 0.0)),
            Mat4::IDENTITY,
        ]);
        assets.add_material(Material::default()); // 0: opaque, single-sided
        assets.add_material(Material {
            alpha_mode: AlphaMode::Mask { cutoff: 0.5 },
            double_sided: true,
            ..Default::default()
        });
        inst[0].material = MaterialId(1);
        let s = TraceScene::from_instances(&assets, &inst);
        // The upper quad (y = 1) is alpha-tested: cut out where u < 0.5.
        let cut = |h: &SurfaceHit| {
            assert_eq!(h.material, 1, "opaque triangles never reach the test");
            h.uv.x < 0.5
        };
        let f = HitFilter {
            cull_back_faces: false,
            cut_out: Some(&cut),
        };
        let down = |x: f32| Ray::new(Vec3::new(x, 5.0, 0.0), Vec3::NEG_Y);
        assert_eq!(s.intersect_with(&down(-0.5), &f).unwrap().t, 5.0); // through the hole
        assert_eq!(s.intersect_with(&down(0.5), &f).unwrap().t, 4.0);
        assert_eq!(s.intersect(&down(-0.5)).unwrap().t, 4.0); // no filter: opaque
        assert!(s.occluded_with(&down(-0.5).with_t_max(4.5), &HitFilter::default()));
        assert!(!s.occluded_with(&down(-0.5).with_t_max(4.5), &f));
        assert!(s.occluded_with(&down(0.5).with_t_max(4.5), &f));
        // From below: the lower quad's back face; single-sided, so culled when asked.
        let up = Ray::new(Vec3::new(0.5, -1.0, 0.0), Vec3::Y);
        let cull = HitFilter {
            cull_back_faces: true,
            cut_out: Some(&cut),
        };
        assert_eq!(s.intersect_with(&up, &f).unwrap().t, 1.0);
        let hit = s.intersect_with(&up, &cull).unwrap();
        assert_eq!(hit.t, 2.0); // the double-sided upper quad's back face stays
        assert!(!s.surface(&up, &hit).front_face);
    }

    #[test]
    fn mirrored_instances_keep_their_front_and_tangent_frame() {
        let (mut assets, _) = quad_scene(&[]);
        assets.meshes[0].tangents = Some(vec![[1.0, 0.0, 0.0, 1.0]; 4]);
        assets.meshes[0].uv1 = Some(vec![[0.25, 0.75]; 4]);
        let mirror = Mat4::from_scale(Vec3::new(-1.0, 1.0, 1.0));
        let inst = [
            InstanceData::new(&assets, MeshId(0), MaterialId(0), Mat4::IDENTITY),
            InstanceData::new(&assets, MeshId(0), MaterialId(0), mirror),
        ];
        for (i, sign) in [(0, 1.0), (1, -1.0)] {
            let s = TraceScene::from_instances(&assets, &inst[i..=i]);
            let ray = Ray::new(Vec3::new(0.3, 2.0, 0.2), Vec3::NEG_Y);
            let surf = s.surface(&ray, &s.intersect(&ray).unwrap());
            assert!(surf.front_face, "instance {i}");
            assert!((surf.shading_normal - Vec3::Y).length() < 1e-6);
            assert!((surf.normal - Vec3::Y).length() < 1e-6);
            assert_eq!(surf.uv1, Vec2::new(0.25, 0.75));
            // World tangent M * (1, 0, 0) = (sign, 0, 0); w times det's sign, so that
            // B = cross(N, T) * w = M * B_object = M * cross(Y, X) = (0, 0, -1) either way.
            let t = surf.tangent.unwrap();
            assert_eq!(t, glam::Vec4::new(sign, 0.0, 0.0, sign));
            assert!((surf.normal.cross(t.truncate()) * t.w - Vec3::NEG_Z).length() < 1e-6);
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
