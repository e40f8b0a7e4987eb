//! The CPU reference against closed forms computed here (not through `lamplight::shading`),
//! against itself across thread counts, and against the GPU renderer.

mod common;

use common::*;
use glam::{Mat4, Vec3};
use lamplight::frame::{FrameData, ViewSettings};
use lamplight::hdr::HdrImage;
use lamplight::reference::{
    Effects, ReferenceError, ReferenceSettings, render_reference, render_reference_with_stats,
};
use lamplight::render::HeadlessRenderer;
use lamplight::scene::{
    LightKind, Material, MaterialId, MeshData, MeshId, Scene, SceneInstance, SceneLight,
};
use std::f32::consts::PI;

const W: u32 = 48;
const H: u32 = 36;

fn white() -> Material {
    Material {
        name: "white".into(),
        base_color: [1.0, 1.0, 1.0, 1.0],
        roughness: 1.0,
        ..Default::default()
    }
}

fn grey(albedo: f32) -> Material {
    Material {
        name: "grey".into(),
        base_color: [albedo, albedo, albedo, 1.0],
        roughness: 0.8,
        ..Default::default()
    }
}

fn add(scene: &mut Scene, mesh: MeshId, material: MaterialId, world: Mat4) {
    scene.instances.push(SceneInstance {
        name: format!("i{}", scene.instances.len()),
        mesh,
        material,
        world,
    });
}

/// A UV sphere of radius 0.5 with smooth normals (like the arena's).
fn sphere(rings: u32, segs: u32) -> MeshData {
    let (mut pos, mut nrm, mut idx) = (Vec::new(), Vec::new(), Vec::new());
    for r in 0..=rings {
        let th = PI * r as f32 / rings as f32;
        for s in 0..=segs {
            let ph = 2.0 * PI * s as f32 / segs as f32;
            let n = [th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin()];
            pos.push(n.map(|c| 0.5 * c));
            nrm.push(n);
        }
    }
    for r in 0..rings {
        for s in 0..segs {
            let a = r * (segs + 1) + s;
            let b = a + segs + 1;
            idx.extend([a, a + 1, b, a + 1, b + 1, b]);
        }
    }
    MeshData::new("sphere", pos, Some(nrm), None, idx)
}

/// A square in the x = 0 plane facing +x, `half` in y and z around the origin.
fn wall(half: f32) -> MeshData {
    MeshData::new(
        "wall",
        vec![
            [0.0, -half, -half],
            [0.0, half, -half],
            [0.0, half, half],
            [0.0, -half, half],
        ],
        Some(vec![[1.0, 0.0, 0.0]; 4]),
        None,
        vec![0, 1, 2, 0, 2, 3],
    )
}

fn view(ambient: Vec3) -> ViewSettings {
    ViewSettings {
        ambient,
        ..Default::default()
    }
}

fn diffuse(effects: Effects, spp: u32) -> ReferenceSettings {
    ReferenceSettings {
        spp,
        seed: 7,
        effects,
        pixel_jitter: false,
        diffuse_only: true,
        environment_sampling: true,
    }
}

/// Where the pixel's centre ray meets the plane y = 0 (rays all point down in these scenes).
fn floor_point(frame: &FrameData, x: u32, y: u32) -> Option<Vec3> {
    let (o, d) = pixel_ray(frame, x, y);
    (d.y < 0.0).then(|| o + d * (-o.y / d.y))
}

/// Largest relative error over pixels whose expected red channel exceeds `floor`,
/// and the count of pixels compared.
fn max_rel_error(img: &HdrImage, expected: &[f32], floor: f32) -> (f32, usize) {
    let mut worst = 0.0f32;
    let mut n = 0;
    for (p, e) in img.pixels.iter().zip(expected) {
        if *e > floor {
            worst = worst.max((p[0] - e).abs() / e);
            n += 1;
        }
    }
    (worst, n)
}

fn point_light(intensity: f32, range: f32, radius: f32) -> LightKind {
    LightKind::Point {
        color: Vec3::ONE,
        intensity,
        range,
        radius,
    }
}

/// The window the lights' range follows: (1 - (d/r)^4)^2, written out here.
fn window(d2: f32, range: f32) -> f32 {
    let x = d2 / (range * range);
    (1.0 - x * x).clamp(0.0, 1.0).powi(2)
}

#[test]
fn point_light_on_a_plane_follows_the_inverse_square_law() {
    let albedo = 0.7;
    let light_pos = Vec3::new(0.5, 1.5, 0.3);
    let (intensity, range) = (30.0, 6.0);
    let scene = plane_scene(
        grey(albedo),
        point_light(intensity, range, 0.0),
        Mat4::from_translation(light_pos),
    );
    let frame = FrameData::from_scene(&scene, W, H, view(Vec3::ZERO));
    let img = render_reference(&frame, &diffuse(Effects::default(), 1), false).unwrap();
    // L = albedo / pi * E, E = I cos(theta) / d^2 * window.
    let expected = |scale: f32| -> Vec<f32> {
        let mut out = Vec::new();
        for y in 0..H {
            for x in 0..W {
                let p = floor_point(&frame, x, y).unwrap();
                let to = light_pos - p;
                let d2 = to.length_squared();
                let cos = to.y / d2.sqrt();
                out.push(albedo / PI * scale * intensity * cos / d2 * window(d2, range));
            }
        }
        out
    };
    let exact = expected(1.0);
    let (err, n) = max_rel_error(&img, &exact, 1e-3);
    eprintln!("point light: max relative error {err:.2e} over {n} pixels");
    assert!(n > (W * H / 3) as usize, "too few lit pixels: {n}");
    assert!(err <= 0.01, "max relative error {err}");
    // Beyond the range nothing at all.
    for (p, e) in img.pixels.iter().zip(&exact) {
        if *e == 0.0 {
            assert_eq!(p[0], 0.0);
        }
    }
    // The check is not vacuous: 2% too bright fails.
    assert!(max_rel_error(&img, &expected(1.02), 1e-3).0 > 0.01);
}

#[test]
fn sphere_light_irradiance_matches_the_analytic_sphere() {
    // A sphere entirely above the plane: E = pi L sin^2(alpha) cos(theta) with
    // sin(alpha) = R/d and L = I / (pi R^2), i.e. I cos(theta) / d^2 — evaluated here.
    let (albedo, radius, intensity, range) = (0.8, 0.8, 10.0, 1000.0);
    let centre = Vec3::new(0.3, 2.0, -0.2);
    let mut scene = plane_scene(
        grey(albedo),
        point_light(intensity, range, radius),
        Mat4::from_translation(centre),
    );
    scene.cameras[0] = camera_looking_at(Vec3::new(0.0, 5.0, 3.0), Vec3::ZERO, 60.0);
    let frame = FrameData::from_scene(&scene, W, H, view(Vec3::ZERO));
    let effects = Effects {
        shadows: true,
        area_lights: true,
        ..Default::default()
    };
    let img = render_reference(&frame, &diffuse(effects, 8192), false).unwrap();
    let expected = |scale: f32| -> Vec<f32> {
        let mut out = Vec::new();
        for y in 0..H {
            for x in 0..W {
                let p = floor_point(&frame, x, y).unwrap();
                let to = centre - p;
                let d2 = to.length_squared();
                let sin2_alpha = radius * radius / d2;
                let cos_theta = to.y / d2.sqrt();
                assert!(to.y >= radius, "sphere must be above the horizon");
                let l = intensity / (PI * radius * radius);
                let e = PI * l * sin2_alpha * cos_theta * window(d2, range);
                out.push(albedo / PI * e * scale);
            }
        }
        out
    };
    let exact = expected(1.0);
    let (err, n) = max_rel_error(&img, &exact, 1e-4);
    let mean: f32 = img
        .pixels
        .iter()
        .zip(&exact)
        .map(|(p, e)| (p[0] - e) / e)
        .sum::<f32>()
        / exact.len() as f32;
    eprintln!("sphere light: max relative error {err:.2e} over {n} pixels, mean {mean:.1e}");
    assert_eq!(n, (W * H) as usize);
    assert!(err <= 0.01, "max relative error {err}");
    assert!(mean.abs() <= 0.002, "biased by {mean}");
    assert!(max_rel_error(&img, &expected(1.02), 1e-4).0 > 0.01);
}

/// A white sphere resting on a white floor under uniform environment radiance.
fn furnace_scene(albedo: f32) -> Scene {
    let mut scene = Scene::default();
    let floor = scene.assets.add_mesh(plane(500.0));
    let ball = scene.assets.add_mesh(sphere(16, 32));
    let m = scene.assets.add_material(Material {
        base_color: [albedo, albedo, albedo, 1.0],
        ..white()
    });
    add(&mut scene, floor, m, Mat4::IDENTITY);
    add(
        &mut scene,
        ball,
        m,
        Mat4::from_scale_rotation_translation(Vec3::splat(2.0), Default::default(), Vec3::Y),
    );
    scene.cameras.push(camera_looking_at(
        Vec3::new(0.0, 5.0, 4.0),
        Vec3::new(0.0, 0.5, 0.0),
        60.0,
    ));
    scene
}

/// Mean relative deviation from the environment and the share of pixels off by more than 3%.
fn furnace_error(img: &HdrImage, env: f32) -> (f32, f32) {
    let n = img.pixels.len() as f32;
    let mean = img.pixels.iter().map(|p| p[0] / env - 1.0).sum::<f32>() / n;
    let off = img
        .pixels
        .iter()
        .filter(|p| (p[0] / env - 1.0).abs() > 0.03)
        .count() as f32
        / n;
    (mean, off)
}

#[test]
fn furnace_white_sphere_disappears_with_many_bounces() {
    let env = 0.5;
    let gi = |bounces| Effects {
        indirect_bounces: bounces,
        ..Default::default()
    };
    let render = |albedo: f32, bounces: u32| {
        let frame = FrameData::from_scene(&furnace_scene(albedo), W, H, view(Vec3::splat(env)));
        render_reference(&frame, &diffuse(gi(bounces), 256), false).unwrap()
    };
    let img = render(1.0, 1000);
    let (mean, off) = furnace_error(&img, env);

    eprintln!(
        "furnace: mean deviation {mean:.2e}, {:.1}% of pixels off by > 3%",
        off * 100.0
    );
    assert!(
        img.pixels
            .iter()
            .all(|p| p != &lamplight::shading::BACKGROUND.to_array())
    );
    assert!(mean.abs() <= 0.01, "mean deviation {mean}");
    assert!(off <= 0.01, "{off} of pixels off by more than 3%");
    // Wrong images fail: one bounce leaves the contact dark, 95% albedo loses energy.
    let (_, off1) = furnace_error(&render(1.0, 1), env);
    assert!(off1 > 0.02, "single bounce passed ({off1})");
    let (mean95, _) = furnace_error(&render(0.95, 1000), env);
    assert!(mean95 < -0.02, "albedo 0.95 passed ({mean95})");
}

/// Whether the segment from `p` to `q` passes through the box `[lo, hi]` (slab test).
fn segment_hits_box(p: Vec3, q: Vec3, lo: Vec3, hi: Vec3) -> bool {
    let d = q - p;
    let (mut t0, mut t1) = (0.0f32, 1.0f32);
    for k in 0..3 {
        if d[k].abs() < 1e-12 {
            if p[k] < lo[k] || p[k] > hi[k] {
                return false;
            }
            continue;
        }
        let (a, b) = ((lo[k] - p[k]) / d[k], (hi[k] - p[k]) / d[k]);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    t0 <= t1
}

#[test]
fn box_over_plane_casts_its_hard_shadow() {
    let light_pos = Vec3::new(0.3, 4.0, 0.2);
    let mut scene = plane_scene(
        grey(0.7),
        point_light(40.0, 20.0, 0.0),
        Mat4::from_translation(light_pos),
    );
    let cube = scene.assets.add_mesh(unit_box());
    add(
        &mut scene,
        cube,
        MaterialId(0),
        Mat4::from_translation(Vec3::new(0.0, 1.5, 0.0)),
    );
    let (lo, hi) = (Vec3::new(-0.5, 1.0, -0.5), Vec3::new(0.5, 2.0, 0.5));
    let frame = FrameData::from_scene(&scene, W, H, settings());
    let shadows = Effects {
        shadows: true,
        ..Default::default()
    };
    let full = |effects| ReferenceSettings {
        effects,
        ..Default::default()
    };
    let shadowed = render_reference(&frame, &full(shadows), false).unwrap();
    let unshadowed = render_reference(&frame, &full(Effects::default()), false).unwrap();
    let ambient = 0.7 * frame.view.settings.ambient.x;
    // Classify floor pixels the camera sees past the box, away from the penumbra edge.
    let check = |img: &HdrImage| -> (usize, usize, usize) {
        let (mut dark, mut lit, mut bad) = (0, 0, 0);
        for y in 0..H {
            for x in 0..W {
                let (o, _) = pixel_ray(&frame, x, y);
                let p = floor_point(&frame, x, y).unwrap();
                if segment_hits_box(o, p, lo, hi) {
                    continue;
                }
                let inside = |q: Vec3| segment_hits_box(q, light_pos, lo, hi);
                let near = [Vec3::X, Vec3::Z, -Vec3::X, -Vec3::Z].map(|d| inside(p + 0.03 * d));
                if near.iter().any(|&n| n != inside(p)) {
                    continue;
                }
                let i = (y * W + x) as usize;
                let got = img.pixels[i][0];
                if inside(p) {
                    dark += 1;
                    bad += ((got - ambient).abs() > 1e-4 * ambient) as usize;
                } else {
                    lit += 1;
                    let want = unshadowed.pixels[i][0];
                    bad += ((got - want).abs() > 1e-5 * want) as usize;
                }
            }
        }
        (dark, lit, bad)
    };
    let (dark, lit, bad) = check(&shadowed);
    eprintln!("hard shadow: {dark} shadowed and {lit} lit floor pixels, {bad} wrong");
    assert!(
        dark >= 40 && lit >= 400,
        "scene does not show a shadow ({dark}, {lit})"
    );
    assert_eq!(bad, 0);
    let (_, _, bad_unshadowed) = check(&unshadowed);
    assert!(bad_unshadowed >= dark, "the unshadowed image passed");
}

/// A floor and a wall meeting at x = 0, lit only by the environment.
fn corner_scene() -> Scene {
    let mut scene = Scene::default();
    let floor = scene.assets.add_mesh(plane(1.0e4));
    let wall = scene.assets.add_mesh(wall(1.0e4));
    let m = scene.assets.add_material(grey(0.8));
    add(&mut scene, floor, m, Mat4::IDENTITY);
    add(&mut scene, wall, m, Mat4::IDENTITY);
    scene.cameras.push(camera_looking_at(
        Vec3::new(3.0, 2.0, 1.0),
        Vec3::new(0.4, 0.4, 0.0),
        70.0,
    ));
    scene
}

/// Cosine-weighted visibility at distance `a` from a perpendicular infinite plane,
/// within radius `r`. Cosine-weighted directions project uniformly onto the unit disk
/// (Malley), and those reaching the other plane within `r` are the disk's segment
/// beyond `c = a / r`: V = 1 - (acos c - c sqrt(1 - c^2)) / pi (0.5 at the corner line,
/// and everywhere as r grows without bound).
fn corner_visibility(a: f32, r: f32) -> f32 {
    let c = (a / r).min(1.0) as f64;
    (1.0 - (c.acos() - c * (1.0 - c * c).sqrt()) / std::f64::consts::PI) as f32
}

#[test]
fn ambient_occlusion_is_one_in_the_open_and_analytic_in_a_corner() {
    let ambient = Vec3::ONE;
    let ao = |r: f32| Effects {
        ambient_occlusion: Some(r),
        ..Default::default()
    };
    // In the open every AO ray escapes: exactly the image without AO.
    let open = plane_scene(grey(0.8), point_light(0.0, 1.0, 0.0), Mat4::IDENTITY);
    let open = FrameData::from_scene(&open, W, H, view(ambient));
    let with = render_reference(&open, &diffuse(ao(5.0), 16), false).unwrap();
    let without = render_reference(&open, &diffuse(Effects::default(), 1), false).unwrap();
    assert_eq!(with, without);

    let frame = FrameData::from_scene(&corner_scene(), W, H, view(ambient));
    // V per pixel from the hit point's distance to the other plane, in bins of c = a / r.
    let score = |img: &HdrImage, r: f32| -> (f32, f32) {
        const BINS: usize = 8;
        let mut got = [0.0f64; BINS];
        let mut want = [0.0f64; BINS];
        let mut n = [0usize; BINS];
        for y in 0..H {
            for x in 0..W {
                let (o, d) = pixel_ray(&frame, x, y);
                let t_floor = if d.y < 0.0 { -o.y / d.y } else { f32::INFINITY };
                let t_wall = if d.x < 0.0 { -o.x / d.x } else { f32::INFINITY };
                let p = o + d * t_floor.min(t_wall);
                let a = if t_floor < t_wall { p.x } else { p.y };
                let bin = (((a / r) * BINS as f32) as usize).min(BINS - 1);
                got[bin] += (img.pixels[(y * W + x) as usize][0] / 0.8) as f64;
                want[bin] += corner_visibility(a, r) as f64;
                n[bin] += 1;
            }
        }
        let mut worst = 0.0f32;
        let mut total = 0.0f64;
        for b in 0..BINS {
            eprintln!(
                "bin {b}: n {} got {:.3} want {:.3}",
                n[b],
                got[b] / n[b].max(1) as f64,
                want[b] / n[b].max(1) as f64
            );
            if n[b] >= 20 {
                worst = worst.max(((got[b] - want[b]) / n[b] as f64).abs() as f32);
            }
            total += got[b] - want[b];
        }
        (worst, (total / (W * H) as f64).abs() as f32)
    };
    for r in [1.0, 1.0e5] {
        let img = render_reference(&frame, &diffuse(ao(r), 256), false).unwrap();
        for y in (0..H).step_by(4) {
            eprintln!(
                "{:?}",
                (0..W)
                    .step_by(4)
                    .map(|x| (img.pixels[(y * W + x) as usize][0] * 100.0).round() / 100.0)
                    .collect::<Vec<_>>()
            );
        }
        let (worst_bin, mean) = score(&img, r);
        eprintln!("corner AO r = {r}: worst bin error {worst_bin:.4}, mean error {mean:.4}");
        assert!(
            worst_bin <= 0.02 && mean <= 0.01,
            "r = {r}: {worst_bin}, {mean}"
        );
    }
    assert!((corner_visibility(0.0, 1.0) - 0.5).abs() < 1e-6);
    // Without AO the corner is fully lit: that image fails.
    let plain = render_reference(&frame, &diffuse(Effects::default(), 1), false).unwrap();
    assert!(score(&plain, 1.0e5).1 > 0.3);
}

#[test]
fn mirror_floor_reflects_the_environment_only_with_reflections() {
    // A white metal at the minimum roughness: F = 1 and nearly all of the GGX lobe
    // leaves above the surface, so it shows the uniform environment. No diffuse part.
    let env = 0.5;
    let mirror = Material {
        base_color: [1.0; 4],
        metallic: 1.0,
        roughness: 0.0,
        ..Default::default()
    };
    let scene = plane_scene(mirror, point_light(0.0, 1.0, 0.0), Mat4::IDENTITY);
    let frame = FrameData::from_scene(&scene, W, H, view(Vec3::splat(env)));
    let settings = |reflections| ReferenceSettings {
        spp: 256,
        effects: Effects {
            reflections,
            ..Default::default()
        },
        ..Default::default()
    };
    let img = render_reference(&frame, &settings(true), false).unwrap();
    let worst = img
        .pixels
        .iter()
        .map(|p| (p[0] / env - 1.0).abs())
        .fold(0.0f32, f32::max);
    let mean = img.pixels.iter().map(|p| p[0] / env - 1.0).sum::<f32>() / img.pixels.len() as f32;
    eprintln!("mirror: mean deviation from the environment {mean:.1e}, worst pixel {worst:.2e}");
    assert!(worst <= 0.02 && mean.abs() <= 0.005, "{worst}, {mean}");
    let off = render_reference(&frame, &settings(false), false).unwrap();
    assert!(
        off.pixels.iter().all(|p| p[0] == 0.0),
        "a metal has no ambient term"
    );
}

/// Every effect at once on a scene with every light type and a glossy metal.
fn busy_frame() -> FrameData {
    let mut scene = plane_scene(
        grey(0.6),
        point_light(20.0, 8.0, 0.3),
        Mat4::from_translation(Vec3::new(1.0, 2.5, 0.5)),
    );
    let metal = scene.assets.add_material(Material {
        base_color: [0.9, 0.7, 0.4, 1.0],
        metallic: 1.0,
        roughness: 0.2,
        ..Default::default()
    });
    let cube = scene.assets.add_mesh(unit_box());
    let ball = scene.assets.add_mesh(sphere(8, 16));
    add(
        &mut scene,
        cube,
        metal,
        Mat4::from_translation(Vec3::new(0.0, 0.5, 0.0)),
    );
    add(
        &mut scene,
        ball,
        MaterialId(0),
        Mat4::from_translation(Vec3::new(-1.0, 0.5, 0.8)),
    );
    scene.lights.push(SceneLight {
        name: "spot".into(),
        kind: LightKind::Spot {
            color: Vec3::new(1.0, 0.8, 0.6),
            intensity: 40.0,
            range: 10.0,
            inner_angle: 0.3,
            outer_angle: 0.6,
            radius: 0.2,
        },
        world: Mat4::look_at_rh(Vec3::new(-2.0, 3.0, 1.0), Vec3::ZERO, Vec3::Y).inverse(),
    });
    scene.lights.push(SceneLight {
        name: "sun".into(),
        kind: LightKind::Directional {
            color: Vec3::ONE,
            illuminance: 1.0,
        },
        world: Mat4::look_at_rh(Vec3::ZERO, Vec3::new(0.3, -1.0, -0.4), Vec3::Y).inverse(),
    });
    FrameData::from_scene(&scene, 32, 24, settings())
}

fn all_effects(seed: u64) -> ReferenceSettings {
    ReferenceSettings {
        spp: 4,
        seed,
        effects: Effects::parse("shadows,area,ao=0.5,reflections,gi=2").unwrap(),
        pixel_jitter: true,
        diffuse_only: false,
        environment_sampling: true,
    }
}

#[test]
fn same_seed_same_image_whatever_the_thread_count() {
    let frame = busy_frame();
    let in_pool = |threads: usize, seed: u64| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| render_reference(&frame, &all_effects(seed), false).unwrap())
    };
    let bits =
        |img: &HdrImage| -> Vec<u32> { img.pixels.iter().flatten().map(|c| c.to_bits()).collect() };
    let one = in_pool(1, 11);
    let two = in_pool(2, 11);
    assert_eq!(bits(&one), bits(&two), "1 and 2 threads differ");
    assert!(one.pixels.iter().flatten().all(|c| c.is_finite()));
    // The comparison can fail: another seed gives another image.
    assert_ne!(bits(&one), bits(&in_pool(2, 12)));
}

#[test]
fn non_finite_inputs_never_reach_the_output() {
    let mut scene = Scene::default();
    let floor = scene.assets.add_mesh(plane(50.0));
    let mut bad_mesh = unit_box();
    bad_mesh.positions[0] = [f32::NAN, 0.0, 0.0];
    bad_mesh.normals[1] = [f32::INFINITY, 0.0, 0.0];
    let bad = scene.assets.add_mesh(bad_mesh);
    let ok = scene.assets.add_material(grey(0.5));
    let poison = scene.assets.add_material(Material {
        roughness: f32::NAN,
        emissive: [f32::INFINITY, 0.0, f32::NAN],
        ..grey(0.5)
    });
    add(&mut scene, floor, ok, Mat4::IDENTITY);
    add(
        &mut scene,
        bad,
        poison,
        Mat4::from_translation(Vec3::new(0.0, 0.5, 0.0)),
    );
    for (kind, at) in [
        (
            point_light(f32::INFINITY, 10.0, 0.2),
            Vec3::new(1.0, 2.0, 0.0),
        ),
        (point_light(f32::NAN, 10.0, 0.0), Vec3::new(-1.0, 2.0, 0.0)),
        (point_light(5.0, 10.0, f32::NAN), Vec3::new(0.0, 2.0, 1.0)),
    ] {
        scene.lights.push(SceneLight {
            name: "bad".into(),
            kind,
            world: Mat4::from_translation(at),
        });
    }
    scene.cameras.push(camera_looking_at(
        Vec3::new(0.0, 3.0, 4.0),
        Vec3::ZERO,
        60.0,
    ));
    let frame = FrameData::from_scene(&scene, 32, 24, settings());
    for settings in [ReferenceSettings::default(), all_effects(1)] {
        let (img, stats) = render_reference_with_stats(&frame, &settings, false).unwrap();
        assert!(
            img.pixels
                .iter()
                .flatten()
                .all(|c| c.is_finite() && *c >= 0.0)
        );
        // The guard was needed: samples did come out non-finite.
        assert!(stats.non_finite_samples > 0, "{stats:?}");
    }
}

#[test]
fn bad_settings_are_typed_errors() {
    let scene = plane_scene(grey(0.5), point_light(1.0, 1.0, 0.0), Mat4::IDENTITY);
    let frame = FrameData::from_scene(&scene, 0, 10, settings());
    assert_eq!(
        render_reference(&frame, &ReferenceSettings::default(), false),
        Err(ReferenceError::ZeroSize {
            width: 0,
            height: 10
        })
    );
    let frame = FrameData::from_scene(&scene, 4, 4, settings());
    let zero = ReferenceSettings {
        spp: 0,
        ..Default::default()
    };
    assert_eq!(
        render_reference(&frame, &zero, false),
        Err(ReferenceError::ZeroSpp)
    );
    for r in [-1.0, 0.0, f32::INFINITY] {
        let ao = ReferenceSettings {
            effects: Effects {
                ambient_occlusion: Some(r),
                ..Default::default()
            },
            ..Default::default()
        };
        assert_eq!(
            render_reference(&frame, &ao, false),
            Err(ReferenceError::AoRadius(r))
        );
    }
}

#[test]
fn cli_writes_exr_and_preview() {
    let dir = std::env::temp_dir().join(format!("lamplight-ref-cli-{}", std::process::id()));
    let (exr, png) = (dir.join("ref.exr"), dir.join("ref.png"));
    let scene = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/scenes/arena_0.gltf");
    // A 40×24, 2-spp reference of the scene writing `out`, with `extra` arguments.
    let run = |out: &std::path::Path, extra: &[&std::ffi::OsStr]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_lamplight"))
            .args([
                "reference",
                scene,
                "--size",
                "40x24",
                "--spp",
                "2",
                "--quiet",
            ])
            .arg("--out")
            .arg(out)
            .args(extra)
            .output()
            .unwrap()
    };
    let out = run(
        &exr,
        &[
            "--effects".as_ref(),
            "shadows,ao=0.5".as_ref(),
            "--preview".as_ref(),
            png.as_os_str(),
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let img = HdrImage::load(&exr).unwrap();
    assert_eq!((img.width, img.height), (40, 24));
    assert_eq!(image::open(&png).unwrap().width(), 40);
    let bad = run(&exr, &["--effects".as_ref(), "fog".as_ref()]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("unknown effect"));
    // `--out` picks the format by extension: a PNG is the display image, not EXR bytes
    let direct = dir.join("direct.png");
    let o = run(&direct, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let shown = image::open(&direct).expect("a real PNG").to_rgba8();
    assert_eq!(shown.dimensions(), (40, 24));
    let lit = shown
        .pixels()
        .filter(|p| p[0].max(p[1]).max(p[2]) > 8)
        .count();
    assert!(
        lit > 40 * 24 / 4,
        "the display image is mostly black: {lit} lit pixels"
    );
    let o = run(&dir.join("ref.tiff"), &[]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("use .exr"));
    assert!(!dir.join("ref.tiff").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn gpu_matches_the_reference_without_shadows() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/scenes/arena_64.gltf");
    let scene = lamplight::scene::load_gltf(std::path::Path::new(path)).unwrap();
    let frame = FrameData::from_scene(&scene, 256, 144, ViewSettings::default());
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    r.keep_hdr(true);
    r.render(&frame).unwrap();
    let gpu_hdr = r.read_hdr().unwrap();
    let gpu_display = r.read_image().unwrap();
    let reference = render_reference(&frame, &ReferenceSettings::default(), false).unwrap();
    save_image(
        "reference_arena_64",
        &reference.to_display(frame.view.settings.exposure.fixed_multiplier().unwrap()),
    );
    save_image("reference_arena_64_gpu", &gpu_display);

    let (mut sum_rel, mut n_rel, mut max_rel, mut over_5) = (0.0f64, 0usize, 0.0f32, 0usize);
    for (g, c) in gpu_hdr.pixels.iter().zip(&reference.pixels) {
        let mut worst = 0.0f32;
        for k in 0..3 {
            if c[k] > 1e-3 {
                let e = (g[k] - c[k]).abs() / c[k];
                sum_rel += e as f64;
                n_rel += 1;
                worst = worst.max(e);
            }
        }
        max_rel = max_rel.max(worst);
        over_5 += (worst > 0.05) as usize;
    }
    let display_error = |img: &image::RgbaImage| -> f64 {
        let want = img.as_raw();
        let got = gpu_display.as_raw();
        let mut sum = 0.0f64;
        for i in (0..want.len()).filter(|i| i % 4 != 3) {
            sum += (want[i] as f64 - got[i] as f64).abs();
        }
        sum / (want.len() / 4 * 3) as f64
    };
    let exposure = frame.view.settings.exposure.fixed_multiplier().unwrap();
    let err = display_error(&reference.to_display(exposure));
    eprintln!(
        "GPU vs reference, arena_64 256x144: mean relative error {:.2e}, max {:.2e} ({} channels; \
         {} of {} pixels off by > 5%, silhouettes); mean abs display error {:.3}/255",
        sum_rel / n_rel as f64,
        max_rel,
        n_rel,
        over_5,
        gpu_hdr.pixels.len(),
        err
    );
    assert!(n_rel > 10_000);
    assert!(err <= 2.0, "mean display error {err}/255");
    // A visibly different image (lights 50% brighter) fails the same bound.
    let mut brighter = (*frame.lights).clone();
    for l in &mut brighter {
        l.radiance *= 1.5;
    }
    let wrong_frame = FrameData {
        lights: std::sync::Arc::new(brighter),
        ..frame.clone()
    };
    let wrong = render_reference(&wrong_frame, &ReferenceSettings::default(), false).unwrap();
    let wrong_err = display_error(&wrong.to_display(exposure));
    eprintln!("... lights 50% brighter: {wrong_err:.3}/255");
    assert!(wrong_err > 2.0, "a wrong image passed ({wrong_err}/255)");

    // Issue 3's acceptance figure: FLIP mean <= 0.02 against the reference, and FLIP
    // rejects the brighter image.
    let flip = lamplight::metrics::flip(&gpu_hdr, &reference, exposure)
        .unwrap()
        .mean;
    let wrong_flip = lamplight::metrics::flip(&gpu_hdr, &wrong, exposure)
        .unwrap()
        .mean;
    eprintln!("FLIP mean: GPU vs reference {flip:.4}, vs the brighter reference {wrong_flip:.4}");
    assert!(flip <= 0.02, "GPU vs reference FLIP mean {flip}");
    assert!(
        wrong_flip > 0.02,
        "FLIP accepted a wrong image ({wrong_flip})"
    );
}

// ---- glTF materials (issue #17) ----

/// A square in the y = 0 plane facing +y, `half` in x and z, with UV
/// `((x + half) / 2 half, (z + half) / 2 half)`.
fn uv_quad(half: f32) -> MeshData {
    let p = [
        [-half, 0.0, -half],
        [half, 0.0, -half],
        [half, 0.0, half],
        [-half, 0.0, half],
    ];
    let uv = p.map(|v| [(v[0] + half) / (2.0 * half), (v[2] + half) / (2.0 * half)]);
    MeshData::new(
        "uv quad",
        p.to_vec(),
        Some(vec![[0.0, 1.0, 0.0]; 4]),
        Some(uv.to_vec()),
        vec![0, 2, 1, 0, 3, 2],
    )
}

/// A nearest-filtered texture of one RGBA8 value per texel (row-major, top row first).
fn texture(scene: &mut Scene, w: u32, h: u32, texels: &[[u8; 4]]) -> lamplight::scene::TextureRef {
    let id = scene.assets.add_texture(lamplight::scene::TextureData {
        name: "t".into(),
        width: w,
        height: h,
        rgba8: texels.concat(),
    });
    lamplight::scene::TextureRef {
        sampler: lamplight::scene::Sampler {
            mag_filter: lamplight::scene::Filter::Nearest,
            ..Default::default()
        },
        ..lamplight::scene::TextureRef::new(id)
    }
}

fn camera_above(scene: &mut Scene, height: f32, yfov_deg: f32) {
    scene.cameras.push(lamplight::scene::SceneCamera {
        name: "above".into(),
        world: Mat4::look_at_rh(Vec3::new(0.0, height, 0.0), Vec3::ZERO, Vec3::Z).inverse(),
        yfov: yfov_deg.to_radians(),
        znear: 0.1,
        aspect: None,
        exposure: None,
    });
}

/// Where a pixel's centre ray crosses the plane y = `y`.
fn crossing(frame: &FrameData, x: u32, y: u32, at: f32) -> Vec3 {
    let (o, d) = pixel_ray(frame, x, y);
    o + d * ((at - o.y) / d.y)
}

#[test]
fn alpha_masked_quad_lets_camera_and_light_rays_through_its_holes() {
    // A white floor under a quad at y = 1 whose left half (u < 0.5, x < 0) is cut out
    // and right half is opaque red; the sun comes from +x at 45 degrees, so the opaque
    // half's shadow falls on the floor under the hole, and the hole's "shadow" (none)
    // on x in (-2, -1).
    let mut scene = Scene::default();
    let floor = scene.assets.add_mesh(plane(500.0));
    let wm = scene.assets.add_material(white());
    add(&mut scene, floor, wm, Mat4::IDENTITY);
    let tex = texture(&mut scene, 2, 1, &[[0, 0, 0, 0], [255, 0, 0, 255]]);
    let quad = scene.assets.add_mesh(uv_quad(1.0));
    let masked = scene.assets.add_material(Material {
        base_color: [1.0; 4],
        base_color_texture: Some(tex),
        alpha_mode: lamplight::scene::AlphaMode::Mask { cutoff: 0.5 },
        ..white()
    });
    add(&mut scene, quad, masked, Mat4::from_translation(Vec3::Y));
    let travel = Vec3::new(-1.0, -1.0, 0.0).normalize();
    let illuminance = 3.0;
    scene.lights.push(SceneLight {
        name: "sun".into(),
        kind: LightKind::Directional {
            color: Vec3::ONE,
            illuminance,
        },
        world: Mat4::from_quat(glam::Quat::from_rotation_arc(Vec3::NEG_Z, travel)),
    });
    camera_above(&mut scene, 6.0, 50.0);
    let frame = FrameData::from_scene(&scene, W, H, view(Vec3::ZERO));
    let shadows = Effects {
        shadows: true,
        ..Default::default()
    };
    let img = render_reference(&frame, &diffuse(shadows, 1), false).unwrap();
    let lit = illuminance * travel.y.abs() / PI;
    let near = |v: f32, edges: &[f32]| edges.iter().any(|e| (v - e).abs() < 0.08);
    let (mut counts, mut bad) = ([0usize; 4], Vec::new());
    for y in 0..H {
        for x in 0..W {
            let (p1, p0) = (crossing(&frame, x, y, 1.0), crossing(&frame, x, y, 0.0));
            if near(p1.x, &[-1.0, 0.0, 1.0])
                || near(p1.z, &[-1.0, 1.0])
                || near(p0.x, &[-2.0, -1.0, 0.0])
                || near(p0.z, &[-1.0, 1.0])
            {
                continue;
            }
            let over_quad = p1.x.abs() < 1.0 && p1.z.abs() < 1.0;
            // The floor point's sun ray crosses y = 1 at x + 1.
            let (sun_x, sun_z) = (p0.x + 1.0, p0.z.abs() < 1.0);
            let (class, want) = if over_quad && p1.x > 0.0 {
                (0, Vec3::new(lit, 0.0, 0.0)) // the opaque red half
            } else if sun_z && (0.0..1.0).contains(&sun_x) {
                (1, Vec3::ZERO) // in the opaque half's shadow (mostly seen through the hole)
            } else if sun_z && (-1.0..0.0).contains(&sun_x) {
                (2, Vec3::splat(lit)) // lit through the hole
            } else {
                (3, Vec3::splat(lit))
            };
            counts[class] += 1;
            let got = Vec3::from(img.pixels[(y * W + x) as usize]);
            if (got - want).abs().max_element() > 1e-4 * lit {
                bad.push((x, y, class, got, want));
            }
        }
    }
    eprintln!("alpha mask: pixels per class {counts:?}");
    assert!(counts.iter().all(|&n| n >= 20), "{counts:?}");
    assert!(
        bad.is_empty(),
        "{} wrong pixels, first {:?}",
        bad.len(),
        bad[0]
    );
    // Through the hole the camera sees the floor: over the hole's middle, no red.
    let (cx, cy) = (0..W * H)
        .map(|i| (i % W, i / W))
        .find(|&(x, y)| {
            let p = crossing(&frame, x, y, 1.0);
            (p.x + 0.5).abs() < 0.2 && p.z.abs() < 0.2
        })
        .unwrap();
    assert_eq!(img.pixels[(cy * W + cx) as usize], [0.0; 3]);
}

#[test]
fn unlit_material_renders_its_base_colour_exactly() {
    let mut scene = plane_scene(
        Material::default(),
        point_light(50.0, 100.0, 0.0),
        Mat4::from_translation(Vec3::new(0.0, 2.0, 0.0)),
    );
    let tex = texture(&mut scene, 1, 1, &[[128, 255, 64, 255]]);
    scene.assets.materials[0] = Material {
        base_color: [0.5, 0.25, 1.0, 1.0],
        base_color_texture: Some(tex),
        emissive: [9.0; 3], // ignored: the base colour is the output
        unlit: true,
        ..Default::default()
    };
    let srgb = lamplight::shading::srgb_to_linear;
    let want = [
        0.5 * srgb(128.0 / 255.0),
        0.25 * srgb(1.0),
        srgb(64.0 / 255.0),
    ];
    let frame = FrameData::from_scene(&scene, W, H, view(Vec3::splat(0.7)));
    let all = Effects {
        shadows: true,
        ambient_occlusion: Some(0.5),
        indirect_bounces: 2,
        ..Default::default()
    };
    for effects in [Effects::default(), all] {
        let img = render_reference(&frame, &diffuse(effects, 4), false).unwrap();
        for p in &img.pixels {
            for k in 0..3 {
                assert!(
                    (p[k] - want[k]).abs() <= 1e-6 * want[k],
                    "{p:?} vs {want:?}"
                );
            }
        }
    }
}

#[test]
fn normal_mapped_plane_under_a_grazing_sun_follows_the_mapped_normal() {
    let travel = -Vec3::new(1.0, 0.15, 0.3).normalize();
    let illuminance = 2.0;
    let mut scene = plane_scene(
        Material::default(),
        LightKind::Directional {
            color: Vec3::ONE,
            illuminance,
        },
        Mat4::from_quat(glam::Quat::from_rotation_arc(Vec3::NEG_Z, travel)),
    );
    // Tangent-space normal (0.6, 0.2, 0.77) in 8 bits, tangent +x, bitangent sign -1.
    let texel = [204u8, 153, 226, 255];
    let tex = texture(&mut scene, 1, 1, &[texel]);
    scene.assets.materials[0] = Material {
        base_color: [0.8, 0.8, 0.8, 1.0],
        normal_texture: Some(tex),
        ..Default::default()
    };
    scene.assets.meshes[0].tangents = Some(vec![[1.0, 0.0, 0.0, -1.0]; 4]);
    // The frame written out: N = +y, T = +x, B = cross(N, T) * w = -z * -1 = +z.
    let c = Vec3::new(texel[0] as f32, texel[1] as f32, texel[2] as f32) / 255.0 * 2.0 - 1.0;
    let mapped = (Vec3::X * c.x + Vec3::Z * c.y + Vec3::Y * c.z).normalize();
    let to_light = -travel;
    let radiance = |n: Vec3| 0.8 * illuminance * n.dot(to_light).max(0.0) / PI;
    let (want, flat) = (radiance(mapped), radiance(Vec3::Y));
    assert!(
        want > 3.0 * flat,
        "the test needs a grazing light ({want} vs {flat})"
    );
    let frame = FrameData::from_scene(&scene, W, H, view(Vec3::ZERO));
    let img = render_reference(&frame, &diffuse(Effects::default(), 1), false).unwrap();
    let (err, n) = max_rel_error(&img, &vec![want; img.pixels.len()], 0.0);
    eprintln!("normal map: max relative error {err:.2e} over {n} pixels ({want} vs flat {flat})");
    assert_eq!(n, (W * H) as usize);
    assert!(err < 1e-4, "max relative error {err}");
}

#[test]
fn emissive_texture_scales_the_emissive_factor_and_back_faces_need_double_sided() {
    let mut scene = Scene::default();
    let tex = texture(&mut scene, 2, 1, &[[255, 128, 0, 255], [0, 64, 255, 255]]);
    let quad = scene.assets.add_mesh(uv_quad(1.0));
    let m = scene.assets.add_material(Material {
        base_color: [0.0, 0.0, 0.0, 1.0],
        emissive: [2.0, 3.0, 4.0],
        emissive_texture: Some(tex),
        ..Default::default()
    });
    add(&mut scene, quad, m, Mat4::IDENTITY);
    camera_above(&mut scene, 4.0, 40.0);
    let srgb = |v: u8| lamplight::shading::srgb_to_linear(v as f32 / 255.0);
    let left = Vec3::new(2.0 * srgb(255), 3.0 * srgb(128), 0.0);
    let right = Vec3::new(0.0, 3.0 * srgb(64), 4.0 * srgb(255));
    let render = |scene: &Scene| {
        let frame = FrameData::from_scene(scene, W, H, view(Vec3::ZERO));
        let img = render_reference(&frame, &diffuse(Effects::default(), 1), false).unwrap();
        (frame, img)
    };
    let (frame, img) = render(&scene);
    let (mut n_left, mut n_right) = (0, 0);
    for y in 0..H {
        for x in 0..W {
            let p = crossing(&frame, x, y, 0.0);
            if p.x.abs() > 0.95 || p.z.abs() > 0.95 || p.x.abs() < 0.05 {
                continue;
            }
            let want = if p.x < 0.0 { left } else { right };
            let got = Vec3::from(img.pixels[(y * W + x) as usize]);
            assert!((got - want).length() < 1e-5, "({x}, {y}): {got} vs {want}");
            *(if p.x < 0.0 { &mut n_left } else { &mut n_right }) += 1;
        }
    }
    assert!(n_left > 50 && n_right > 50);
    // Seen from below: a single-sided quad is culled (the background shows), a
    // double-sided one emits from its back too.
    scene.cameras[0].world =
        Mat4::look_at_rh(Vec3::new(0.0, -4.0, 0.0), Vec3::ZERO, Vec3::Z).inverse();
    let centre = ((H / 2) * W + W / 2) as usize;
    let (_, below) = render(&scene);
    assert_eq!(
        below.pixels[centre],
        lamplight::shading::BACKGROUND.to_array()
    );
    scene.assets.materials[0].double_sided = true;
    let (_, below) = render(&scene);
    let got = Vec3::from(below.pixels[centre]);
    assert!(
        (got - left).length() < 1e-5 || (got - right).length() < 1e-5,
        "{got}"
    );
}

/// A white floor and, 1 m above it, a 1 m emissive square facing down (`facing`) or
/// up, single- or double-sided.
fn emitter_over_floor(facing: bool, double_sided: bool) -> Scene {
    let mut scene = Scene::default();
    let floor = scene.assets.add_mesh(plane(500.0));
    let wm = scene.assets.add_material(white());
    add(&mut scene, floor, wm, Mat4::IDENTITY);
    let quad = scene.assets.add_mesh(uv_quad(0.5));
    let lamp = scene.assets.add_material(Material {
        base_color: [0.0, 0.0, 0.0, 1.0],
        emissive: [5.0, 5.0, 5.0],
        double_sided,
        ..Default::default()
    });
    let flip = if facing {
        Mat4::from_rotation_x(PI)
    } else {
        Mat4::IDENTITY
    };
    add(
        &mut scene,
        quad,
        lamp,
        Mat4::from_translation(Vec3::Y) * flip,
    );
    // Below the lamp, looking down at the floor: the lamp is out of view.
    scene.cameras.push(camera_looking_at(
        Vec3::new(0.0, 0.5, 2.0),
        Vec3::ZERO,
        20.0,
    ));
    scene
}

#[test]
fn double_sided_emitters_light_from_both_faces() {
    let mean_floor = |facing, double_sided| {
        let scene = emitter_over_floor(facing, double_sided);
        let frame = FrameData::from_scene(&scene, W, H, view(Vec3::ZERO));
        let gi = Effects {
            indirect_bounces: 1,
            ..Default::default()
        };
        let img = render_reference(&frame, &diffuse(gi, 256), false).unwrap();
        let mut sum = 0.0f64;
        for y in 0..H {
            for x in 0..W {
                assert!(
                    floor_point(&frame, x, y).is_some(),
                    "the camera sees only floor"
                );
                sum += img.pixels[(y * W + x) as usize][0] as f64;
            }
        }
        sum / (W * H) as f64
    };
    let facing = mean_floor(true, false);
    let away_double = mean_floor(false, true);
    let away_single = mean_floor(false, false);
    eprintln!(
        "emitter over floor: facing {facing:.4}, away double-sided {away_double:.4}, \
         away single-sided {away_single:.4}"
    );
    assert!(facing > 0.05, "{facing}");
    assert!(
        (away_double / facing - 1.0).abs() < 0.03,
        "{away_double} vs {facing}"
    );
    assert_eq!(away_single, 0.0);
}
