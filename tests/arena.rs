//! The built-in arena scene against the shared `assets/scenes/arena_N.gltf` files.

use glam::{Mat4, Vec3};
use lamplight::scene::{
    ArenaLayout, LightKind, Scene, arena_light_position, arena_scene, load_gltf,
};
use std::path::Path;

const EPS: f32 = 1e-5;

fn close(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= EPS)
}

fn close_mat(a: &Mat4, b: &Mat4) -> bool {
    close(&a.to_cols_array(), &b.to_cols_array())
}

fn light_parts(kind: &LightKind) -> (Vec3, f32, f32) {
    match *kind {
        LightKind::Point {
            color,
            intensity,
            range,
            ..
        } => (color, intensity, range),
        other => panic!("arena lights are point lights, got {other:?}"),
    }
}

fn assert_same(built: &Scene, loaded: &Scene, what: &str) {
    assert_eq!(
        built.instances.len(),
        loaded.instances.len(),
        "{what}: instances"
    );
    for (i, (a, b)) in built.instances.iter().zip(&loaded.instances).enumerate() {
        assert_eq!(a.name, b.name, "{what}: instance {i}");
        assert!(
            close_mat(&a.world, &b.world),
            "{what}: instance {i} world\n{}\n{}",
            a.world,
            b.world
        );
        let (ma, mb) = (
            &built.assets.materials[a.material.0 as usize],
            &loaded.assets.materials[b.material.0 as usize],
        );
        assert_eq!(a.material, b.material, "{what}: instance {i} material");
        assert_eq!(ma.name, mb.name);
        assert!(
            close(&ma.base_color, &mb.base_color)
                && (ma.metallic - mb.metallic).abs() <= EPS
                && (ma.roughness - mb.roughness).abs() <= EPS,
            "{what}: material {ma:?} vs {mb:?}"
        );
        let (ga, gb) = (
            &built.assets.meshes[a.mesh.0 as usize],
            &loaded.assets.meshes[b.mesh.0 as usize],
        );
        assert_eq!(ga.indices, gb.indices, "{what}: instance {i} indices");
        assert!(
            close(ga.positions.as_flattened(), gb.positions.as_flattened()),
            "{what}: instance {i} positions"
        );
        assert!(
            close(ga.normals.as_flattened(), gb.normals.as_flattened()),
            "{what}: instance {i} normals"
        );
    }
    assert_eq!(
        built.assets.materials.len(),
        loaded.assets.materials.len(),
        "{what}: materials"
    );
    assert_eq!(built.lights.len(), loaded.lights.len(), "{what}: lights");
    for (i, (a, b)) in built.lights.iter().zip(&loaded.lights).enumerate() {
        assert_eq!(a.name, b.name);
        assert!(
            close_mat(&a.world, &b.world),
            "{what}: light {i} at {} vs {}",
            a.world.w_axis,
            b.world.w_axis
        );
        let ((ca, ia, ra), (cb, ib, rb)) = (light_parts(&a.kind), light_parts(&b.kind));
        assert!(
            close(&ca.to_array(), &cb.to_array()) && ia == ib && ra == rb,
            "{what}: light {i} {:?} vs {:?}",
            a.kind,
            b.kind
        );
    }
    assert_eq!(built.cameras.len(), 1);
    assert_eq!(loaded.cameras.len(), 1);
    let (a, b) = (&built.cameras[0], &loaded.cameras[0]);
    assert!(
        close_mat(&a.world, &b.world),
        "{what}: camera\n{}\n{}",
        a.world,
        b.world
    );
    assert!(
        (a.yfov - b.yfov).abs() <= EPS
            && (a.znear - b.znear).abs() <= EPS
            && close(&[a.aspect.unwrap()], &[b.aspect.unwrap()]),
        "{what}: {a:?} vs {b:?}"
    );
    assert_eq!(built.nodes.len(), loaded.nodes.len(), "{what}: nodes");
    for (a, b) in built.nodes.iter().zip(&loaded.nodes) {
        assert!(
            a.name == b.name && a.parent == b.parent && close_mat(&a.world, &b.world),
            "{what}: node {} vs {}",
            a.name,
            b.name
        );
    }
}

#[test]
fn arena_matches_the_shared_gltf_files() {
    for lights in [0, 64, 256] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join(format!("assets/scenes/arena_{lights}.gltf"));
        let loaded = load_gltf(&path).unwrap();
        let built = arena_scene(&ArenaLayout { lights, seed: 1 });
        assert_same(&built, &loaded, &format!("arena_{lights}"));
    }
}

#[test]
fn arena_layout() {
    let scene = arena_scene(&ArenaLayout {
        lights: 64,
        seed: 1,
    });
    assert_eq!(scene.instances.len(), 257);
    assert_eq!(
        scene.assets.meshes.len(),
        3,
        "floor, box and sphere are shared by every instance"
    );
    assert_eq!(scene.assets.materials.len(), 8);
    assert_eq!(scene.lights.len(), 64);
    assert!(scene.warnings.is_empty());
    let sphere = &scene.assets.meshes[2];
    assert_eq!(
        (sphere.positions.len(), sphere.indices.len()),
        (17 * 33, 16 * 32 * 6)
    );
    let bounds = scene.bounds();
    assert_eq!(
        (bounds.min.x, bounds.max.x, bounds.min.y),
        (-32.0, 32.0, 0.0)
    );
    for light in &scene.lights {
        let p = light.world.w_axis.truncate();
        assert!(
            p.x.abs() <= 32.0 && p.z.abs() <= 32.0 && (0.3..=2.0).contains(&p.y),
            "{p}"
        );
    }
    let other = arena_scene(&ArenaLayout {
        lights: 64,
        seed: 2,
    });
    assert_ne!(
        other.lights[0].world, scene.lights[0].world,
        "the seed moves the lights"
    );
    assert_ne!(
        other.instances[1].world, scene.instances[1].world,
        "and the object heights"
    );
}

#[test]
fn light_orbit_stays_small_and_in_height() {
    let bases = [
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(10.0, 0.3, -5.0),
        Vec3::new(-31.0, 2.0, 31.0),
        Vec3::new(3.0, 5.0, 3.0),
    ];
    for (k, &base) in bases.iter().enumerate() {
        for index in [0, 1, 2, 7, 63, 1000, 4095] {
            let mut prev = arena_light_position(base, index, 0.0);
            for step in 1..=2000 {
                let t = step as f32 * 0.05;
                let p = arena_light_position(base, index, t);
                let r = Vec3::new(p.x - base.x, 0.0, p.z - base.z).length();
                assert!((r - 1.5).abs() < 1e-3, "light {index} radius {r}");
                assert!((0.3..=2.0).contains(&p.y), "light {index} height {}", p.y);
                assert!(
                    p.distance(prev) < 0.1,
                    "light {index} jumps at t={t} (base {k})"
                );
                prev = p;
            }
        }
    }
    let base = Vec3::new(0.0, 1.0, 0.0);
    assert_eq!(
        arena_light_position(base, 5, 3.25),
        arena_light_position(base, 5, 3.25),
        "deterministic"
    );
    assert_ne!(
        arena_light_position(base, 5, 0.0),
        arena_light_position(base, 5, 2.0),
        "it moves"
    );
    let starts: Vec<Vec3> = (0..8).map(|i| arena_light_position(base, i, 0.0)).collect();
    for i in 0..8 {
        for j in i + 1..8 {
            assert!(
                starts[i].distance(starts[j]) > 1e-3,
                "lights {i} and {j} share a phase"
            );
        }
    }
    // Speeds differ per light: the angle covered in 10 s is not the same for all.
    let swept = |i: usize| {
        let (a, b) = (
            arena_light_position(base, i, 0.0),
            arena_light_position(base, i, 0.1),
        );
        a.distance(b)
    };
    assert!(
        (0..8).map(swept).fold(f32::INFINITY, f32::min)
            < 0.9 * (0..8).map(swept).fold(0.0, f32::max)
    );
}
