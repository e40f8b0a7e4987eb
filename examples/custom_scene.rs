//! A bare `World` + `Schedule` game: meshes and lights spawned as entities, the
//! lamplight plugin installed by hand, frames rendered headless to PNG.
//!
//! `cargo run --release --example custom_scene` writes `out/custom_scene.png`.

use bevy_ecs::prelude::*;
use glam::{Quat, Vec3};
use lamplight::ecs::prelude::*;
use lamplight::render::{GpuContext, HeadlessRenderer};
use lamplight::scene::{Assets, Material, MeshData};

fn cube() -> MeshData {
    let mut p = Vec::new();
    let mut i = Vec::new();
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            let n = Vec3::from(std::array::from_fn(|k| if k == axis { sign } else { 0.0 }));
            let u = Vec3::from(std::array::from_fn(|k| {
                if k == (axis + 1) % 3 { 1.0 } else { 0.0 }
            }));
            let v = n.cross(u);
            let base = p.len() as u32;
            for (a, b) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                p.push((0.5 * (n + a * u + b * v)).to_array());
            }
            i.extend([0, 1, 2, 0, 2, 3].map(|k| base + k));
        }
    }
    // Normals are generated from the faces (flat per face since vertices are not shared).
    MeshData::new("cube", p, None, None, i)
}

/// Spins every cube a little each frame (a game system, ordered before lamplight's).
fn spin(mut q: Query<&mut Transform, With<MeshHandle>>) {
    for mut t in &mut q {
        if t.translation.y > 0.0 {
            t.rotation = Quat::from_rotation_y(0.2) * t.rotation;
        }
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut world = World::new();
    let mut schedule = Schedule::default();
    LamplightPlugin.install(&mut world, &mut schedule);
    schedule.add_systems(spin.before(LamplightSet::Bounds));

    let mut assets = Assets::default();
    let cube = assets.add_mesh(cube());
    let floor = assets.add_material(Material {
        name: "floor".into(),
        base_color: [0.6, 0.6, 0.6, 1.0],
        roughness: 0.8,
        ..Default::default()
    });
    let gold = assets.add_material(Material {
        name: "gold".into(),
        base_color: [1.0, 0.77, 0.34, 1.0],
        metallic: 1.0,
        roughness: 0.3,
        ..Default::default()
    });
    let red = assets.add_material(Material {
        name: "red".into(),
        base_color: [0.8, 0.1, 0.1, 1.0],
        roughness: 0.5,
        ..Default::default()
    });
    world.insert_resource(AssetStore(assets.into()));
    world.insert_resource(RenderSize {
        width: 960,
        height: 540,
    });

    world.spawn((
        Transform::from_xyz(0.0, -0.5, 0.0).with_scale(Vec3::new(20.0, 1.0, 20.0)),
        MeshHandle(cube),
        MaterialHandle(floor),
    ));
    for (k, x) in [-2.0f32, 0.0, 2.0].into_iter().enumerate() {
        let material = if k == 1 { gold } else { red };
        world.spawn((
            Transform::from_xyz(x, 0.6, 0.0).with_rotation(Quat::from_rotation_y(0.4 * k as f32)),
            MeshHandle(cube),
            MaterialHandle(material),
        ));
    }
    world.spawn((
        Transform::from_xyz(-2.0, 2.5, 2.0),
        PointLight {
            color: Vec3::new(1.0, 0.8, 0.6),
            intensity: 40.0,
            range: 10.0,
            radius: 0.0,
        },
    ));
    world.spawn((
        Transform::from_xyz(2.5, 3.0, 1.0).looking_at(Vec3::new(2.0, 0.0, 0.0), Vec3::Y),
        SpotLight {
            color: Vec3::new(0.5, 0.7, 1.0),
            intensity: 120.0,
            range: 12.0,
            inner_angle: 0.3,
            outer_angle: 0.5,
            radius: 0.0,
        },
    ));
    world.spawn((
        Transform::IDENTITY.looking_to(Vec3::new(-0.3, -1.0, -0.5), Vec3::Y),
        DirectionalLight {
            color: Vec3::ONE,
            illuminance: 0.3,
        },
    ));
    world.spawn((
        Transform::from_xyz(0.0, 3.0, 7.0).looking_at(Vec3::new(0.0, 0.5, 0.0), Vec3::Y),
        Camera::default(),
    ));

    let ctx = GpuContext::headless()?;
    world.insert_resource(RenderOutput::Headless(Box::new(HeadlessRenderer::new(
        &ctx,
    ))));
    for _ in 0..3 {
        schedule.run(&mut world);
        world.clear_trackers();
    }
    let stats = world
        .resource::<LastFrameStats>()
        .stats
        .clone()
        .expect("rendered");
    let RenderOutput::Headless(renderer) = world.resource::<RenderOutput>() else {
        unreachable!()
    };
    let out = std::path::Path::new("out/custom_scene.png");
    lamplight::io::write_png(out, &renderer.read_image()?)?;
    println!(
        "{} draws, {:.1} ms -> {}",
        stats.draws,
        stats.wall_ms,
        out.display()
    );
    Ok(())
}
