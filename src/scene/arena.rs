//! The built-in arena demo scene, built in memory exactly as `assets/scenes/make_arena.py`
//! writes `arena_N.gltf`: a 64 m floor, a 16 × 16 grid of boxes and spheres in 8
//! materials, N point lights of range 5 m from a seeded generator, one camera.

use super::{
    LightKind, Material, MaterialId, MeshData, MeshId, Scene, SceneCamera, SceneInstance,
    SceneLight, SceneNode,
};
use glam::{Mat4, Quat, Vec3, Vec4};
use std::f64::consts::PI;

/// Parameters of the built-in arena demo scene.
#[derive(Clone, Debug)]
pub struct ArenaLayout {
    pub lights: usize,
    /// Seed of the generator that places object heights and lights (the files use 1).
    pub seed: u32,
}

impl Default for ArenaLayout {
    fn default() -> Self {
        ArenaLayout {
            lights: 64,
            seed: 1,
        }
    }
}

/// The generator of `make_arena.py`: a 32-bit LCG yielding values in [0, 1).
struct Lcg(u32);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        self.0 as f64 / 4_294_967_296.0
    }
}

type Geometry = (Vec<[f32; 3]>, Vec<[f32; 3]>, Vec<u32>);

/// A unit cube centred on the origin, four vertices per face.
fn cube() -> Geometry {
    let (mut pos, mut nrm, mut idx) = (Vec::new(), Vec::new(), Vec::new());
    for axis in 0..3 {
        for sign in [-1.0f64, 1.0] {
            let mut n = [0.0f64; 3];
            n[axis] = sign;
            let (mut u, mut v) = ([0.0f64; 3], [0.0f64; 3]);
            u[(axis + 1) % 3] = 1.0;
            v[(axis + 2) % 3] = 1.0;
            let base = pos.len() as u32;
            for (a, b) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                pos.push(std::array::from_fn(|i| {
                    (0.5 * (n[i] + a * u[i] + b * v[i])) as f32
                }));
                nrm.push(n.map(|c| c as f32));
            }
            let quad = if sign > 0.0 {
                [0, 1, 2, 0, 2, 3]
            } else {
                [0, 2, 1, 0, 3, 2]
            };
            idx.extend(quad.map(|q| base + q));
        }
    }
    (pos, nrm, idx)
}

/// A UV sphere of diameter 1.
fn sphere(rings: u32, segs: u32) -> Geometry {
    let (pos, nrm, idx) = unit_sphere(rings, segs);
    (
        pos.into_iter().map(|p| p.map(|c| 0.5 * c)).collect(),
        nrm,
        idx,
    )
}

/// A UV sphere of radius 1 about the origin: `rings` latitude bands of `segs` quads,
/// for tests and benchmarks that need a curved surface.
pub fn uv_sphere(rings: u32, segs: u32) -> MeshData {
    let (pos, nrm, idx) = unit_sphere(rings, segs);
    MeshData::new("sphere", pos, Some(nrm), None, idx)
}

/// Positions (equal to the normals), normals and indices of a unit UV sphere, computed
/// in f64 so the arena's spheres match `make_arena.py`'s.
fn unit_sphere(rings: u32, segs: u32) -> Geometry {
    let (mut pos, mut idx) = (Vec::new(), Vec::new());
    for r in 0..=rings {
        let th = PI * r as f64 / rings as f64;
        for s in 0..=segs {
            let ph = 2.0 * PI * s as f64 / segs as f64;
            pos.push([th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin()].map(|c| c as f32));
        }
    }
    for r in 0..rings {
        for s in 0..segs {
            let a = r * (segs + 1) + s;
            let b = a + segs + 1;
            idx.extend([a, a + 1, b, a + 1, b + 1, b]);
        }
    }
    (pos.clone(), pos, idx)
}

/// The 64 m × 64 m floor facing +Y.
fn floor() -> Geometry {
    (
        vec![
            [-32.0, 0.0, -32.0],
            [32.0, 0.0, -32.0],
            [32.0, 0.0, 32.0],
            [-32.0, 0.0, 32.0],
        ],
        vec![[0.0, 1.0, 0.0]; 4],
        vec![0, 2, 1, 0, 3, 2],
    )
}

const PALETTE: [[f64; 3]; 8] = [
    [0.8, 0.8, 0.8],
    [0.8, 0.2, 0.2],
    [0.2, 0.7, 0.2],
    [0.2, 0.3, 0.8],
    [0.9, 0.7, 0.2],
    [0.6, 0.3, 0.7],
    [0.3, 0.7, 0.7],
    [0.5, 0.5, 0.5],
];

/// Builds the arena scene; `arena_scene(&ArenaLayout { lights: N, seed: 1 })` matches
/// `assets/scenes/arena_N.gltf`.
pub fn arena_scene(layout: &ArenaLayout) -> Scene {
    let mut scene = Scene::default();
    let mut mesh = |name: &str, (p, n, i): Geometry| {
        scene
            .assets
            .add_mesh(MeshData::new(name, p, Some(n), None, i).with_lods())
    };
    let meshes: [MeshId; 3] = [
        mesh("floor", floor()),
        mesh("box", cube()),
        mesh("sphere", sphere(16, 32)),
    ];
    let [floor_mesh, box_mesh, sphere_mesh] = meshes;
    for (i, c) in PALETTE.iter().enumerate() {
        scene.assets.add_material(Material {
            name: format!("mat{i}"),
            base_color: [c[0] as f32, c[1] as f32, c[2] as f32, 1.0],
            base_color_texture: None,
            metallic: if i == 7 { 1.0 } else { 0.0 },
            roughness: (0.3 + 0.08 * i as f64) as f32,
            emissive: [0.0; 3],
            ..Default::default()
        });
    }

    let add_node = |scene: &mut Scene, name: String, world: Mat4| {
        scene.nodes.push(SceneNode {
            name: name.clone(),
            parent: None,
            local: world,
            world,
        });
        name
    };
    let name = add_node(&mut scene, "floor".into(), Mat4::IDENTITY);
    scene.instances.push(SceneInstance {
        name,
        mesh: floor_mesh,
        material: MaterialId(0),
        world: Mat4::IDENTITY,
    });

    let mut rnd = Lcg(layout.seed);
    for gx in 0..16u32 {
        for gz in 0..16u32 {
            let is_box = (gx + gz) % 2 == 0;
            let h = 0.5 + 2.5 * rnd.next();
            let (scale, y) = if is_box {
                ([1.0, h, 1.0], h / 2.0)
            } else {
                ([1.2; 3], 0.6)
            };
            let translation = Vec3::new(
                (-30.0 + 4.0 * gx as f64) as f32,
                y as f32,
                (-30.0 + 4.0 * gz as f64) as f32,
            );
            let world = Mat4::from_scale_rotation_translation(
                Vec3::from(scale.map(|s| s as f32)),
                Quat::IDENTITY,
                translation,
            );
            let shape = if is_box { "box" } else { "sphere" };
            let name = add_node(&mut scene, format!("{shape}_{gx}_{gz}"), world);
            let material = MaterialId(1 + (gx * 16 + gz) % 7);
            scene.instances.push(SceneInstance {
                name,
                mesh: if is_box { box_mesh } else { sphere_mesh },
                material,
                world,
            });
        }
    }

    for i in 0..layout.lights {
        let color: [f64; 3] = std::array::from_fn(|_| 0.3 + 0.7 * rnd.next());
        let position: [f64; 3] = [
            -32.0 + 64.0 * rnd.next(),
            0.3 + 1.7 * rnd.next(),
            -32.0 + 64.0 * rnd.next(),
        ];
        let world = Mat4::from_translation(Vec3::from(position.map(|c| c as f32)));
        let name = add_node(&mut scene, format!("light{i}"), world);
        let kind = LightKind::Point {
            color: Vec3::from(color.map(|c| c as f32)),
            intensity: 20.0,
            range: 5.0,
            radius: 0.0,
        };
        scene.lights.push(SceneLight { name, kind, world });
    }

    // At (0, 20, 40), pitched down to look at the origin.
    let pitch = 20f64.atan2(40.0);
    let q = Vec4::new(
        -(pitch / 2.0).sin() as f32,
        0.0,
        0.0,
        (pitch / 2.0).cos() as f32,
    );
    let world = Mat4::from_scale_rotation_translation(
        Vec3::ONE,
        Quat::from_vec4(q.normalize()),
        Vec3::new(0.0, 20.0, 40.0),
    );
    let name = add_node(&mut scene, "camera".into(), world);
    scene.cameras.push(SceneCamera {
        name,
        world,
        yfov: 60f64.to_radians() as f32,
        znear: 0.1,
        aspect: Some((16.0f64 / 9.0) as f32),
        exposure: None,
    });
    scene
}

/// Where arena light `index` is at `time` seconds when the demo animates it: on a
/// horizontal circle of radius 1.5 m around `base`, with a per-light phase, speed and
/// direction, bobbing slightly; the height stays within 0.3–2.0 m.
pub fn arena_light_position(base: Vec3, index: usize, time: f32) -> Vec3 {
    const RADIUS: f32 = 1.5;
    let hash = |salt: u32| {
        ((index as u32 ^ salt).wrapping_mul(0x9E37_79B9) >> 8) as f32 / (1u32 << 24) as f32
    };
    let phase = std::f32::consts::TAU * hash(0);
    let direction = if index.is_multiple_of(2) { 1.0 } else { -1.0 };
    let speed = direction * (0.3 + 0.5 * hash(0x5BD1_E995)); // rad/s
    let angle = phase + (speed * time).rem_euclid(std::f32::consts::TAU);
    let bob = 0.2 * (3.0 * angle).sin(); // periodic in the angle, so wrapping it is seamless
    Vec3::new(
        base.x + RADIUS * angle.cos(),
        (base.y + bob).clamp(0.3, 2.0),
        base.z + RADIUS * angle.sin(),
    )
}
