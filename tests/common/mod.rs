//! Shared helpers of the GPU tests: a device, small scenes, and an exact per-pixel comparator.
#![allow(dead_code)]

use glam::{Mat4, Vec3};
use lamplight::frame::{FrameData, ViewSettings};
use lamplight::render::GpuContext;
use lamplight::scene::{
    LightKind, Material, MeshData, Scene, SceneCamera, SceneInstance, SceneLight,
};

/// The real GPU device (lavapipe in CI). Tests fail, not skip, without one.
pub fn gpu() -> GpuContext {
    GpuContext::headless().unwrap_or_else(|e| panic!("GPU tests need a Vulkan driver: {e}"))
}

pub fn plane(half: f32) -> MeshData {
    let p = vec![
        [-half, 0.0, -half],
        [half, 0.0, -half],
        [half, 0.0, half],
        [-half, 0.0, half],
    ];
    MeshData::new(
        "plane",
        p,
        Some(vec![[0.0, 1.0, 0.0]; 4]),
        None,
        vec![0, 2, 1, 0, 3, 2],
    )
}

pub fn unit_box() -> MeshData {
    let mut pos = Vec::new();
    let mut nrm = Vec::new();
    let mut idx = Vec::new();
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            let mut n = [0.0f32; 3];
            n[axis] = sign;
            let mut u = [0.0f32; 3];
            u[(axis + 1) % 3] = 1.0;
            let mut v = [0.0f32; 3];
            v[(axis + 2) % 3] = 1.0;
            let base = pos.len() as u32;
            for (a, b) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                pos.push(std::array::from_fn(|i| 0.5 * (n[i] + a * u[i] + b * v[i])));
                nrm.push(n);
            }
            let quad: [u32; 6] = if sign > 0.0 {
                [0, 1, 2, 0, 2, 3]
            } else {
                [0, 2, 1, 0, 3, 2]
            };
            idx.extend(quad.iter().map(|q| base + q));
        }
    }
    MeshData::new("box", pos, Some(nrm), None, idx)
}

pub fn camera_looking_at(eye: Vec3, target: Vec3, yfov_deg: f32) -> SceneCamera {
    SceneCamera {
        name: "test".into(),
        world: Mat4::look_at_rh(eye, target, Vec3::Y).inverse(),
        yfov: yfov_deg.to_radians(),
        znear: 0.1,
        aspect: None,
        exposure: None,
    }
}

/// A large plane under one light, seen obliquely: every pixel hits the plane.
pub fn plane_scene(material: Material, light: LightKind, light_world: Mat4) -> Scene {
    let mut scene = Scene::default();
    let mesh = scene.assets.add_mesh(plane(500.0));
    let mat = scene.assets.add_material(material);
    scene.instances.push(SceneInstance {
        name: "floor".into(),
        mesh,
        material: mat,
        world: Mat4::IDENTITY,
    });
    scene.lights.push(SceneLight {
        name: "light".into(),
        kind: light,
        world: light_world,
    });
    scene.cameras.push(camera_looking_at(
        Vec3::new(0.0, 5.0, 5.0),
        Vec3::ZERO,
        60.0,
    ));
    scene
}

/// World-space ray through the centre of pixel (x, y).
pub fn pixel_ray(frame: &FrameData, x: u32, y: u32) -> (Vec3, Vec3) {
    let v = &frame.view;
    let ndc_x = (x as f32 + 0.5) / v.width as f32 * 2.0 - 1.0;
    let ndc_y = 1.0 - (y as f32 + 0.5) / v.height as f32 * 2.0;
    let dir_view = Vec3::new(
        ndc_x / v.clip_from_view.x_axis.x,
        ndc_y / v.clip_from_view.y_axis.y,
        -1.0,
    );
    (
        v.position(),
        v.world_from_view.transform_vector3(dir_view).normalize(),
    )
}

/// The defaults with the adapter-dependent `auto` effects pinned off, so a test sees the
/// same frame on lavapipe and on a hardware GPU.
pub fn settings() -> ViewSettings {
    ViewSettings {
        anti_aliasing: lamplight::frame::AntiAliasing::Off,
        ambient_occlusion: lamplight::frame::AmbientOcclusion {
            mode: lamplight::frame::AoMode::Off,
            ..lamplight::frame::AmbientOcclusion::DEFAULT
        },
        ..ViewSettings::default()
    }
}

/// Per-pixel comparison: every channel within `[lo (1 - rel) - abs, hi (1 + rel) + abs]`.
#[derive(Debug)]
pub struct Comparison {
    /// Pixels compared, failing pixels, and the largest deviation from the bracket's midpoint.
    pub pixels: usize,
    pub failures: usize,
    pub max_abs: f32,
    pub max_rel: f32,
    pub first_failure: Option<(usize, [f32; 3], [f32; 3])>,
}

pub fn compare_bracket(
    actual: &[[f32; 3]],
    lo: &[[f32; 3]],
    hi: &[[f32; 3]],
    rel: f32,
    abs: f32,
) -> Comparison {
    assert!(
        actual.len() == lo.len() && lo.len() == hi.len(),
        "images differ in size"
    );
    let mut c = Comparison {
        pixels: actual.len(),
        failures: 0,
        max_abs: 0.0,
        max_rel: 0.0,
        first_failure: None,
    };
    for (i, ((a, l), h)) in actual.iter().zip(lo).zip(hi).enumerate() {
        let mut bad = false;
        for k in 0..3 {
            let (l, h) = (l[k].min(h[k]), l[k].max(h[k]));
            if !a[k].is_finite() || a[k] < l * (1.0 - rel) - abs || a[k] > h * (1.0 + rel) + abs {
                bad = true;
            }
            let e = 0.5 * (l + h);
            let d = (a[k] - e).abs();
            c.max_abs = c.max_abs.max(d);
            if e > 1e-2 {
                c.max_rel = c.max_rel.max(d / e);
            }
        }
        if bad {
            c.failures += 1;
            c.first_failure.get_or_insert((i, *a, *l));
        }
    }
    c
}

/// Saves an image under `target/test-images/` for a person to look at.
pub fn save_image(name: &str, img: &image::RgbaImage) {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/test-images");
    lamplight::io::write_png(&dir.join(format!("{name}.png")), img).expect("write test image");
}

/// Adds an instance of `mesh` with `material` at `world`; returns its index.
pub fn add(scene: &mut Scene, mesh: MeshData, material: Material, world: Mat4) -> usize {
    let mesh = scene.assets.add_mesh(mesh);
    let material = scene.assets.add_material(material);
    scene.instances.push(SceneInstance {
        name: format!("obj{}", scene.instances.len()),
        mesh,
        material,
        world,
    });
    scene.instances.len() - 1
}

/// A 4 m floor with a unit box of `box_material` on it, lit by one small point light.
pub fn two_boxes(box_material: Material) -> Scene {
    let mut s = Scene::default();
    add(&mut s, plane(2.0), Material::default(), Mat4::IDENTITY);
    add(
        &mut s,
        unit_box(),
        box_material,
        Mat4::from_translation(Vec3::new(0.0, 0.5, 0.0)),
    );
    s.lights.push(SceneLight {
        name: "bulb".into(),
        kind: LightKind::Point {
            color: Vec3::ONE,
            intensity: 8.0,
            range: 100.0,
            radius: 0.2,
        },
        world: Mat4::from_translation(Vec3::new(1.0, 2.0, 0.5)),
    });
    s
}

/// A unit UV sphere about the origin: `rings` latitude bands of `segs` quads.
pub fn sphere(rings: u32, segs: u32) -> MeshData {
    lamplight::scene::uv_sphere(rings, segs)
}
