//! Mesh levels of detail (issue 24.3): the simplified levels have fewer triangles and
//! stay near the full surface within the simplifier's reported error, open borders are
//! kept, the level choice has hysteresis, and an arena frame with levels is within
//! FLIP 0.01 of full detail while a far-too-coarse level forced up close is not. Shadow
//! maps draw their casters at the coarsest level within a texel of the map: the choice
//! against the texel size worked out by hand, and a shadowed arena frame within FLIP
//! 0.01 of full detail with fewer caster triangles.

mod common;

use common::{camera_looking_at, gpu, plane};
use glam::{Mat4, Vec3};
use lamplight::frame::{Exposure, FrameData, GeometrySettings, ShadowSettings, ViewSettings};
use lamplight::metrics::flip_display;
use lamplight::render::HeadlessRenderer;
use lamplight::render::geometry::{HYSTERESIS, choose_level};
use lamplight::render::passes::shadows::caster_level;
use lamplight::scene::lod::{LOD_TARGETS, MAX_RELATIVE_ERROR, generate};
use lamplight::scene::{
    ArenaLayout, LightKind, Material, MeshData, Scene, SceneInstance, SceneLight, arena_scene,
    uv_sphere,
};

/// Distance from `p` to triangle `abc`.
fn point_triangle(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> f32 {
    let n = (b - a).cross(c - a);
    if n.length_squared() < 1e-20 {
        return [(a, b), (b, c), (c, a)]
            .iter()
            .map(|&(u, v)| point_segment(p, u, v))
            .fold(f32::MAX, f32::min);
    }
    let n = n.normalize();
    let q = p - n * n.dot(p - a);
    let inside = [(a, b), (b, c), (c, a)]
        .iter()
        .all(|&(u, v)| (v - u).cross(q - u).dot(n) >= -1e-7);
    if inside {
        (p - q).length()
    } else {
        [(a, b), (b, c), (c, a)]
            .iter()
            .map(|&(u, v)| point_segment(p, u, v))
            .fold(f32::MAX, f32::min)
    }
}

fn point_segment(p: Vec3, a: Vec3, b: Vec3) -> f32 {
    let d = b - a;
    let t = if d.length_squared() > 0.0 {
        ((p - a).dot(d) / d.length_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + d * t)).length()
}

/// The largest distance from a vertex or triangle centre of `from` to the surface `to`.
fn one_sided(mesh: &MeshData, from: &[u32], to: &[u32]) -> f32 {
    let v = |i: u32| Vec3::from(mesh.positions[i as usize]);
    let mut points: Vec<Vec3> = from.iter().map(|&i| v(i)).collect();
    points.extend(
        from.chunks_exact(3)
            .map(|t| (v(t[0]) + v(t[1]) + v(t[2])) / 3.0),
    );
    points
        .iter()
        .map(|&p| {
            to.chunks_exact(3)
                .map(|t| point_triangle(p, v(t[0]), v(t[1]), v(t[2])))
                .fold(f32::MAX, f32::min)
        })
        .fold(0.0, f32::max)
}

#[test]
fn levels_have_fewer_triangles_and_stay_within_the_reported_error() {
    let sphere = uv_sphere(16, 32);
    let lods = generate(&sphere);
    assert!(
        lods.len() >= 2,
        "a 1024-triangle sphere gets levels: {}",
        lods.len()
    );
    let mut previous = sphere.indices.len();
    let extent = 2.0; // the unit sphere's extent, meshoptimizer's scale
    for (k, l) in lods.iter().enumerate() {
        assert!(l.indices.len() < previous, "level {k} has fewer triangles");
        assert!(
            l.indices.len() <= (sphere.indices.len() as f32 * LOD_TARGETS[k] * 1.5) as usize,
            "level {k}: {} indices for target {}",
            l.indices.len(),
            LOD_TARGETS[k]
        );
        assert!(l.error > 0.0 && l.error <= MAX_RELATIVE_ERROR * extent * 1.01);
        previous = l.indices.len();
        // Both ways between the level and the full surface: within the stored error
        // (the reported one, or the measured distance where that is larger; plus a
        // float tolerance).
        let away = one_sided(&sphere, &l.indices, &sphere.indices);
        let back = one_sided(&sphere, &sphere.indices, &l.indices);
        assert!(
            away.max(back) <= l.error + 1e-5,
            "level {k}: surface {away:.5} / {back:.5} away, reported error {:.5}",
            l.error
        );
    }
    // A box and a quad cannot be simplified: no levels.
    assert!(generate(&common::unit_box()).is_empty());
    assert!(generate(&plane(1.0)).is_empty());
}

#[test]
fn open_borders_are_kept() {
    // The arena's sphere cut at its equator: the 32 equator vertices are an open
    // border, and every level must keep them.
    let sphere = lamplight::scene::uv_sphere(16, 32);
    let pos = sphere.positions.clone();
    let y = |i: u32| pos[i as usize][1];
    let idx: Vec<u32> = sphere
        .indices
        .chunks_exact(3)
        .filter(|t| t.iter().all(|&i| y(i) > -1e-4))
        .flatten()
        .copied()
        .collect();
    let border: Vec<u32> = {
        let mut b: Vec<u32> = idx.iter().copied().filter(|&i| y(i).abs() < 1e-4).collect();
        b.sort_unstable();
        b.dedup();
        b
    };
    assert!(
        border.len() >= 32,
        "the cut has an equator: {}",
        border.len()
    );
    let dome = MeshData::new("dome", pos.clone(), Some(sphere.normals.clone()), None, idx);
    let lods = generate(&dome);
    assert!(!lods.is_empty(), "a 512-triangle dome gets levels");
    for (k, l) in lods.iter().enumerate() {
        for b in &border {
            assert!(l.indices.contains(b), "level {k} dropped border vertex {b}");
        }
    }
}

#[test]
fn level_choice_has_hysteresis() {
    let errors = [0.0, 0.01, 0.04];
    let (threshold, ppu) = (0.5, 600.0);
    // Level 1's error projects to exactly `threshold` at this distance.
    let d_switch = 0.01 * ppu / threshold;
    // Between HYSTERESIS × threshold and threshold: whichever level it had, it keeps.
    let d = d_switch / (0.5 * (1.0 + HYSTERESIS));
    assert_eq!(choose_level(&errors, 1.0, d, ppu, threshold, Some(0)), 0);
    assert_eq!(choose_level(&errors, 1.0, d, ppu, threshold, Some(1)), 1);
    // Far enough below the band it coarsens; above the threshold it refines.
    assert_eq!(
        choose_level(&errors, 1.0, d_switch * 1.6, ppu, threshold, Some(0)),
        1
    );
    assert_eq!(
        choose_level(&errors, 1.0, d_switch * 0.9, ppu, threshold, Some(1)),
        0
    );
    // An instance wobbling ±3 % about the switching distance settles and stays.
    let mut level = None;
    let mut switches = 0;
    for f in 0..200 {
        let wobble = 1.0 + 0.03 * if f % 2 == 0 { 1.0 } else { -1.0 };
        let l = choose_level(&errors, 1.0, d_switch * wobble, ppu, threshold, level);
        if level.is_some_and(|p| p != l) {
            switches += 1;
        }
        level = Some(l);
    }
    assert!(switches <= 1, "{switches} switches in 200 frames");
    // Without hysteresis (no previous level) the same wobble flips every frame: the
    // test above can fail.
    let flips = (0..200)
        .map(|f| {
            let wobble = 1.0 + 0.03 * if f % 2 == 0 { 1.0 } else { -1.0 };
            choose_level(&errors, 1.0, d_switch * wobble, ppu, threshold, None)
        })
        .collect::<Vec<_>>()
        .windows(2)
        .filter(|w| w[0] != w[1])
        .count();
    assert!(flips > 100, "{flips}");
}

fn settings(geometry: GeometrySettings) -> ViewSettings {
    ViewSettings {
        exposure: Exposure::Manual(0.5),
        geometry,
        ..Default::default()
    }
}

fn render(r: &mut HeadlessRenderer, frame: &FrameData, frames: u32) -> image::RgbaImage {
    for _ in 0..frames {
        r.render(frame).unwrap();
    }
    r.read_image().unwrap()
}

#[test]
fn arena_frames_with_levels_are_within_flip_of_full_detail_and_switch_rarely() {
    let ctx = gpu();
    let scene = arena_scene(&ArenaLayout {
        lights: 64,
        seed: 1,
    });
    let (w, h) = (1280, 720);
    let full = FrameData::from_scene(&scene, w, h, settings(GeometrySettings::FULL));
    let lod = FrameData::from_scene(
        &scene,
        w,
        h,
        settings(GeometrySettings {
            occlusion: false,
            ..GeometrySettings::REDUCED
        }),
    );
    let mut r = HeadlessRenderer::new(&ctx);
    let reference = render(&mut r, &full, 1);
    let stats = r.render(&lod).unwrap();
    let g = &stats.geometry;
    assert!(
        g.instances_per_level.iter().skip(1).sum::<u32>() > 0,
        "some instances at a coarser level: {g:?}"
    );
    assert!(g.gbuffer_triangles * 2 < g.full_triangles, "{g:?}");
    assert_eq!(
        g.triangles_per_level.iter().sum::<u64>(),
        g.gbuffer_triangles
    );
    let image = r.read_image().unwrap();
    common::save_image("lod_arena_levels", &image);
    let f = flip_display(&image, &reference).unwrap();
    assert!(f.mean <= 0.01, "FLIP {:.5}", f.mean);
    assert!(f.mean > 0.0, "the levels change something");
    // The camera creeping forward, a frame at a time: few instances change level,
    // none back and forth.
    let mut switches = 0;
    for step in 0..6 {
        let mut frame = lod.clone();
        let t = Mat4::from_translation(Vec3::new(0.0, 0.0, -0.002 * (step % 2) as f32));
        frame.view.world_from_view = t * frame.view.world_from_view;
        frame.view.view_from_world = frame.view.world_from_view.inverse();
        switches += r.render(&frame).unwrap().geometry.level_switches;
    }
    assert_eq!(
        switches, 0,
        "levels flicker while the camera wobbles by 2 mm"
    );
}

#[test]
fn a_far_too_coarse_level_up_close_fails_the_flip_bound() {
    let ctx = gpu();
    let mut scene = Scene::default();
    let floor = scene.assets.add_mesh(plane(20.0));
    let sphere = scene.assets.add_mesh(uv_sphere(16, 32).with_lods());
    let mat = scene.assets.add_material(Material {
        base_color: [0.8, 0.5, 0.3, 1.0],
        roughness: 0.4,
        ..Default::default()
    });
    for (mesh, world) in [
        (floor, Mat4::IDENTITY),
        (sphere, Mat4::from_translation(Vec3::new(0.0, 1.0, 0.0))),
    ] {
        scene.instances.push(SceneInstance {
            name: "i".into(),
            mesh,
            material: mat,
            world,
        });
    }
    scene.lights.push(SceneLight {
        name: "l".into(),
        kind: LightKind::Point {
            color: Vec3::ONE,
            intensity: 60.0,
            range: 20.0,
            radius: 0.0,
        },
        world: Mat4::from_translation(Vec3::new(2.0, 4.0, 3.0)),
    });
    scene.cameras.push(camera_looking_at(
        Vec3::new(0.0, 1.5, 3.5),
        Vec3::new(0.0, 1.0, 0.0),
        50.0,
    ));
    let (w, h) = (640, 360);
    let mut r = HeadlessRenderer::new(&ctx);
    let reference = render(
        &mut r,
        &FrameData::from_scene(&scene, w, h, settings(GeometrySettings::FULL)),
        1,
    );
    // Chosen by projected error up close: full detail, the same image.
    let auto = FrameData::from_scene(&scene, w, h, settings(GeometrySettings::REDUCED));
    let chosen = render(&mut r, &auto, 1);
    let s = r.render(&auto).unwrap();
    assert_eq!(s.geometry.instances_per_level[0], 2, "{:?}", s.geometry);
    assert!(flip_display(&chosen, &reference).unwrap().mean <= 0.01);
    // The coarsest level forced: visibly faceted, beyond the bound.
    let forced = FrameData::from_scene(
        &scene,
        w,
        h,
        settings(GeometrySettings {
            force_lod: Some(9),
            ..GeometrySettings::REDUCED
        }),
    );
    let coarse = render(&mut r, &forced, 1);
    common::save_image("lod_forced_coarse", &coarse);
    let f = flip_display(&coarse, &reference).unwrap();
    assert!(f.mean > 0.01, "FLIP {:.5} of a 12 % level at 2.5 m", f.mean);
}

#[test]
fn shadow_casters_take_the_coarsest_level_within_a_map_texel() {
    // A 90° face of a 256² map looking down -z from the origin: at depth d one texel
    // spans 2 d / 256 world units.
    let clip = Mat4::perspective_rh(std::f32::consts::FRAC_PI_2, 1.0, 0.05, 100.0)
        * Mat4::look_at_rh(Vec3::ZERO, -Vec3::Z, Vec3::Y);
    let errors = [0.0, 0.004, 0.02, 0.1];
    let texel = |d: f32| 2.0 * d / 256.0;
    let unit_box = |z: f32| {
        (
            Vec3::new(-0.5, -0.5, z - 0.5),
            Vec3::new(0.5, 0.5, z + 0.5),
            1.0,
        )
    };
    for z in [-0.6f32, -1.0, -2.0, -5.0, -12.0, -40.0, -90.0] {
        let level = caster_level(&errors, [unit_box(z)].into_iter(), &clip, 256, 1.0);
        // The nearest corner's depth is -z - 0.5; the level's error must fit one texel
        // there, and the next coarser one must not (or there is none).
        let d = -z - 0.5;
        assert!(errors[level] <= texel(d) * 1.0001, "z {z}: level {level}");
        if level + 1 < errors.len() {
            assert!(
                errors[level + 1] > texel(d),
                "z {z}: level {level} is not the coarsest"
            );
        }
    }
    // The run takes the level its nearest caster allows; a scale of 3 triples the error.
    let near_and_far = [unit_box(-2.0), unit_box(-40.0)];
    assert_eq!(
        caster_level(&errors, near_and_far.into_iter(), &clip, 256, 1.0),
        caster_level(&errors, [unit_box(-2.0)].into_iter(), &clip, 256, 1.0)
    );
    let (lo, hi, _) = unit_box(-5.0);
    let scaled = caster_level(&errors, [(lo, hi, 3.0)].into_iter(), &clip, 256, 1.0);
    let plain = caster_level(&errors, [(lo, hi, 1.0)].into_iter(), &clip, 256, 1.0);
    assert!(scaled < plain, "{scaled} {plain}");
    // A caster reaching the light's plane keeps full detail.
    let straddling = (Vec3::new(-0.5, -0.5, -1.0), Vec3::new(0.5, 0.5, 0.5), 1.0);
    assert_eq!(
        caster_level(&errors, [straddling].into_iter(), &clip, 256, 1.0),
        0
    );
}

#[test]
fn a_shadowed_arena_frame_with_caster_levels_is_within_flip_of_full_detail() {
    let ctx = gpu();
    let scene = arena_scene(&ArenaLayout {
        lights: 64,
        seed: 1,
    });
    let (w, h) = (640, 360);
    let shadowed = |geometry| {
        let mut f = FrameData::from_scene(&scene, w, h, settings(geometry));
        for l in std::sync::Arc::make_mut(&mut f.lights) {
            l.shadows = ShadowSettings::on(1024);
        }
        f
    };
    let full = shadowed(GeometrySettings::FULL);
    let lod = shadowed(GeometrySettings {
        occlusion: false,
        ..GeometrySettings::REDUCED
    });
    let mut r = HeadlessRenderer::new(&ctx);
    let reference = render(&mut r, &full, 1);
    let full_atlas = r.render(&full).unwrap().shadow_atlas;
    assert_eq!(full_atlas.triangles, full_atlas.triangles_full);
    // A fresh renderer: the maps are drawn again, with the casters' levels.
    let mut r = HeadlessRenderer::new(&ctx);
    let stats = r.render(&lod).unwrap();
    let a = &stats.shadow_atlas;
    assert!(a.rendered > 300, "{a:?}");
    assert!(
        (a.triangles as f64) < 0.7 * a.triangles_full as f64,
        "casters drawn coarser: {} of {} triangles",
        a.triangles,
        a.triangles_full
    );
    let image = r.read_image().unwrap();
    common::save_image("lod_arena_shadowed", &image);
    let f = flip_display(&image, &reference).unwrap();
    assert!(f.mean <= 0.01, "FLIP {:.5}", f.mean);
}

#[test]
fn forward_methods_draw_the_views_levels_like_the_gbuffer() {
    use lamplight::frame::LightingMethod;
    let ctx = gpu();
    let scene = arena_scene(&ArenaLayout {
        lights: 64,
        seed: 1,
    });
    let (w, h) = (640, 360);
    let image = |method: LightingMethod, geometry: GeometrySettings| {
        let mut s = settings(geometry);
        s.lighting = method;
        let f = FrameData::from_scene(&scene, w, h, s);
        let mut r = HeadlessRenderer::new(&ctx);
        let stats = r.render(&f).unwrap();
        (r.read_image().unwrap(), stats.geometry)
    };
    let reduced = GeometrySettings {
        occlusion: false,
        ..GeometrySettings::REDUCED
    };
    let (deferred_full, _) = image(LightingMethod::DeferredNaive, GeometrySettings::FULL);
    let (deferred_lod, g) = image(LightingMethod::DeferredNaive, reduced);
    assert!(g.gbuffer_triangles * 2 < g.full_triangles, "{g:?}");
    for method in [
        LightingMethod::ForwardNaive,
        LightingMethod::ForwardLists,
        LightingMethod::ForwardMultipass,
    ] {
        let (full, _) = image(method, GeometrySettings::FULL);
        let (lod, g) = image(method, reduced);
        assert!(
            g.gbuffer_triangles * 2 < g.full_triangles,
            "{method:?}: {g:?}"
        );
        common::save_image(&format!("lod_{}", method.name()), &lod);
        // Coarser, but within the bound of full detail (a level drawn in the depth
        // pre-pass and not in a light pass would leave holes far above it) ...
        let against_full = flip_display(&lod, &full).unwrap().mean;
        assert!(
            against_full > 0.0 && against_full <= 0.01,
            "{method:?}: FLIP {against_full:.5} against full detail"
        );
        // ... and the same levels as the G-buffer: forward at its levels is as close to
        // deferred at its levels as the two are at full detail.
        let base = flip_display(&full, &deferred_full).unwrap().mean;
        let same = flip_display(&lod, &deferred_lod).unwrap().mean;
        assert!(
            same <= base + 0.001,
            "{method:?}: FLIP to deferred {same:.5} with levels, {base:.5} without"
        );
    }
}
