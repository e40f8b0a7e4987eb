//! Every implemented lighting method against `deferred-naive` on the real driver:
//! culling must be conservative, so the images match to within rounding.

mod common;

use common::*;
use glam::{Mat4, Vec3};
use lamplight::frame::{DebugView, FrameData, LightingMethod, ShadowSettings, ViewSettings};
use lamplight::render::renderer::implemented;
use lamplight::render::{HeadlessRenderer, ShadowMapState};
use lamplight::scene::{LightKind, Material, Scene, SceneLight, load_gltf};
use std::path::Path;

const W: u32 = 320;
const H: u32 = 180;

fn methods() -> Vec<LightingMethod> {
    LightingMethod::ALL
        .into_iter()
        .filter(|m| {
            *m != LightingMethod::DeferredNaive && *m != LightingMethod::Auto && implemented(*m)
        })
        .collect()
}

/// Methods that shade while rasterising without a depth pre-pass, so they also shade
/// fragments that a nearer one later covers.
fn overdraws(m: LightingMethod) -> bool {
    matches!(
        m,
        LightingMethod::ForwardNaive | LightingMethod::ForwardLists
    )
}

fn render(
    r: &mut HeadlessRenderer,
    scene: &Scene,
    method: LightingMethod,
    w: u32,
    h: u32,
) -> (image::RgbaImage, lamplight::render::FrameStats) {
    render_shadowed(r, scene, method, w, h, 0)
}

/// `shadow_resolution` > 0: every light casts shadows with maps that size.
fn render_shadowed(
    r: &mut HeadlessRenderer,
    scene: &Scene,
    method: LightingMethod,
    w: u32,
    h: u32,
    shadow_resolution: u32,
) -> (image::RgbaImage, lamplight::render::FrameStats) {
    let mut frame = FrameData::from_scene(
        scene,
        w,
        h,
        ViewSettings {
            lighting: method,
            count_light_evaluations: true,
            ..Default::default()
        },
    );
    if shadow_resolution > 0 {
        let mut lights = (*frame.lights).clone();
        for l in &mut lights {
            l.shadows = ShadowSettings::on(shadow_resolution);
        }
        frame.lights = std::sync::Arc::new(lights);
    }
    let stats = r.render(&frame).unwrap();
    assert_eq!(stats.method, method.name(), "{}", stats.method_reason);
    (r.read_image().unwrap(), stats)
}

/// Largest per-channel difference and the number of pixels that differ at all.
fn diff(a: &image::RgbaImage, b: &image::RgbaImage) -> (u8, usize) {
    let mut worst = 0;
    let mut n = 0;
    for (p, q) in a.pixels().zip(b.pixels()) {
        let d =
            p.0.iter()
                .zip(q.0.iter())
                .map(|(x, y)| x.abs_diff(*y))
                .max()
                .unwrap();
        worst = worst.max(d);
        n += (d > 0) as usize;
    }
    (worst, n)
}

/// Largest channel difference, pixels that differ, and FLIP mean.
fn image_error(reference: &image::RgbaImage, img: &image::RgbaImage) -> (u8, usize, f64) {
    let (worst, n) = diff(reference, img);
    let flip = lamplight::metrics::flip_display(img, reference)
        .unwrap()
        .mean;
    (worst, n, flip)
}

/// The bar for "the same image": max channel difference ≤ 2/255, FLIP ≤ 0.001.
fn same_image(reference: &image::RgbaImage, img: &image::RgbaImage) -> Result<(), String> {
    let (worst, n, flip) = image_error(reference, img);
    if worst > 2 || flip > 0.001 {
        return Err(format!(
            "max diff {worst}/255 over {n} px, FLIP {flip:.5} (limits 2/255, 0.001)"
        ));
    }
    Ok(())
}

fn assert_all_methods_match(name: &str, scene: &Scene, w: u32, h: u32) {
    assert_all_methods_match_shadowed(name, scene, w, h, 0)
}

fn assert_all_methods_match_shadowed(name: &str, scene: &Scene, w: u32, h: u32, shadows: u32) {
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let render = |r: &mut HeadlessRenderer, scene: &Scene, m: LightingMethod, w: u32, h: u32| {
        render_shadowed(r, scene, m, w, h, shadows)
    };
    let (reference, ref_stats) = render(&mut r, scene, LightingMethod::DeferredNaive, w, h);
    if shadows > 0 {
        let maps = ref_stats.shadow_maps.len() - ref_stats.shadow_maps_in(ShadowMapState::Skipped);
        assert!(maps > 0, "{name}: no shadow map was used");
    }
    eprintln!(
        "{name}: deferred-naive {} evaluations, {} useful",
        ref_stats.light_evaluations.unwrap(),
        ref_stats.useful_light_evaluations.unwrap()
    );
    let (mean, _) = luma(&reference);
    assert!(mean > 5.0, "{name}: the reference image is black");
    for m in methods() {
        let (img, stats) = render(&mut r, scene, m, w, h);
        let (worst, n, flip) = image_error(&reference, &img);
        eprintln!(
            "{name}: {} max diff {worst}/255 over {n} px, FLIP {flip:.5}, {} of {} evaluations \
             (naive), {} useful",
            m.name(),
            stats.light_evaluations.unwrap(),
            ref_stats.light_evaluations.unwrap(),
            stats.useful_light_evaluations.unwrap()
        );
        if let Err(e) = same_image(&reference, &img) {
            save_image(&format!("{name}_{}", m.name()), &img);
            save_image(&format!("{name}_deferred-naive"), &reference);
            panic!("{name}: {} against deferred-naive: {e}", m.name());
        }
        // Shadowed frames of the light-list methods run the shadow code only on the
        // tiles the shadow stencil marks: the image above is the proof that is exact.
        if shadows > 0
            && matches!(
                m,
                LightingMethod::DeferredTiled | LightingMethod::DeferredClustered
            )
        {
            assert!(
                stats
                    .passes
                    .iter()
                    .any(|p| p.name == "shadow_stencil" && p.ran),
                "{name}: {} did not split its shading by the shadow stencil",
                m.name()
            );
        }
        // Culling may only skip work that contributes nothing.
        if overdraws(m) {
            // Every hidden fragment drawn before the visible one is shaded too: the
            // visible fragments alone give naive's count, overdraw only adds to it.
            assert!(
                stats.useful_light_evaluations >= ref_stats.useful_light_evaluations,
                "{name}: {} lost useful light evaluations",
                m.name()
            );
        } else {
            assert_eq!(
                stats.useful_light_evaluations,
                ref_stats.useful_light_evaluations,
                "{name}: {} lost (or gained) useful light evaluations",
                m.name()
            );
        }
    }
}

fn luma(img: &image::RgbaImage) -> (f64, f64) {
    let l: Vec<f64> = img
        .pixels()
        .map(|p| 0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64)
        .collect();
    let mean = l.iter().sum::<f64>() / l.len() as f64;
    (
        mean,
        (l.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / l.len() as f64).sqrt(),
    )
}

fn arena(n: usize) -> Scene {
    load_gltf(&Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("assets/scenes/arena_{n}.gltf")))
        .unwrap()
}

fn point(p: Vec3, c: Vec3, intensity: f32, range: f32) -> SceneLight {
    SceneLight {
        name: "p".into(),
        kind: LightKind::Point {
            color: c,
            intensity,
            range,
            radius: 0.0,
        },
        world: Mat4::from_translation(p),
    }
}

#[test]
fn the_comparison_rejects_a_frame_missing_one_light() {
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let mut scene = arena(64);
    let (reference, _) = render(&mut r, &scene, LightingMethod::DeferredNaive, W, H);
    // Drop the light that lights the most pixels: as if culling lost it.
    let count = |img: &image::RgbaImage, reference: &image::RgbaImage| diff(reference, img).1;
    let mut worst = (0, 0);
    for k in 0..scene.lights.len() {
        let mut s = scene.clone();
        s.lights.remove(k);
        let (img, _) = render(&mut r, &s, LightingMethod::DeferredNaive, W, H);
        let c = count(&img, &reference);
        if c > worst.1 {
            worst = (k, c);
        }
    }
    assert!(worst.1 > 0, "no light of arena_64 is visible");
    scene.lights.remove(worst.0);
    let (img, _) = render(&mut r, &scene, LightingMethod::DeferredNaive, W, H);
    let (d, n, flip) = image_error(&reference, &img);
    eprintln!("one light dropped: max diff {d}/255 over {n} px, FLIP {flip:.5}");
    assert!(same_image(&reference, &img).is_err());
    assert!(same_image(&reference, &reference).is_ok());
}

#[test]
fn shadowed_lights_match_naive() {
    let scene =
        load_gltf(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/shadows_spot.gltf"))
            .unwrap();
    assert_all_methods_match_shadowed("shadows_spot", &scene, W, H, 512);
}

#[test]
fn arena_256_matches_naive() {
    assert_all_methods_match("arena_256", &arena(256), W, H);
}

#[test]
fn arena_1024_matches_naive() {
    assert_all_methods_match("arena_1024", &arena(1024), 256, 144);
}

#[test]
fn lights_at_the_near_plane_and_around_the_camera_match_naive() {
    let mut scene = plane_scene(
        Material::default(),
        LightKind::Point {
            color: Vec3::ONE,
            intensity: 5.0,
            range: 3.0,
            radius: 0.0,
        },
        Mat4::from_translation(Vec3::new(0.0, 0.5, 0.0)),
    );
    let cam = scene.cameras[0].world.w_axis.truncate();
    let forward = scene.cameras[0].world.transform_vector3(Vec3::NEG_Z);
    // The camera sits inside a large light; others straddle the near plane or sit just behind it.
    scene
        .lights
        .push(point(cam, Vec3::new(1.0, 0.6, 0.3), 30.0, 9.0));
    for (k, d) in [0.05f32, 0.1, 0.15, -0.05, -1.0].into_iter().enumerate() {
        let side = Vec3::new(k as f32 - 2.0, 0.0, 0.0) * 0.7;
        scene.lights.push(point(
            cam + forward * d + side,
            Vec3::new(0.3, 0.8, 1.0),
            20.0,
            6.5,
        ));
    }
    assert_all_methods_match("near_plane", &scene, W, H);
}

#[test]
fn lights_behind_geometry_and_grazing_spots_match_naive() {
    let mut scene = plane_scene(
        Material::default(),
        LightKind::Point {
            color: Vec3::ONE,
            intensity: 5.0,
            range: 3.0,
            radius: 0.0,
        },
        Mat4::from_translation(Vec3::new(0.0, 0.5, 0.0)),
    );
    // Below the floor: in range of floor pixels only through the plane (their light arrives from behind).
    scene
        .lights
        .push(point(Vec3::new(1.0, -0.5, 0.0), Vec3::ONE, 20.0, 2.0));
    // Spots skimming the floor at 1-5 degrees, wide and narrow cones.
    for (k, deg) in [1.0f32, 2.0, 5.0].into_iter().enumerate() {
        let from = Vec3::new(-4.0 + 3.0 * k as f32, 0.2, 1.0);
        let dir = Vec3::new(0.2, -deg.to_radians().tan(), -1.0).normalize();
        let world = Mat4::look_at_rh(from, from + dir, Vec3::Y).inverse();
        let outer = [0.1f32, 0.5, 1.2][k];
        scene.lights.push(SceneLight {
            name: "spot".into(),
            kind: LightKind::Spot {
                color: Vec3::new(1.0, 0.8, 0.5),
                intensity: 80.0,
                range: 12.0,
                inner_angle: outer * 0.5,
                outer_angle: outer,
                radius: 0.0,
            },
            world,
        });
    }
    assert_all_methods_match("grazing", &scene, W, H);
}

#[test]
fn crowded_tiles_and_clusters_grow_their_lists_instead_of_overflowing() {
    // 3000 lights around one spot: more than the former fixed capacities of a tile
    // (1024) or a cluster (256) could list. The lists grow to hold them all.
    let mut scene = plane_scene(
        Material::default(),
        LightKind::Point {
            color: Vec3::ONE,
            intensity: 1.0,
            range: 2.0,
            radius: 0.0,
        },
        Mat4::from_translation(Vec3::new(0.0, 0.5, 0.0)),
    );
    for i in 0..3000 {
        let a = i as f32 * 2.399;
        let r = 0.02 * (i as f32).sqrt();
        scene.lights.push(point(
            Vec3::new(r * a.cos(), 0.3, r * a.sin()),
            Vec3::new(0.01, 0.008, 0.006),
            1.0,
            2.5,
        ));
    }
    assert_all_methods_match("crowded", &scene, 160, 90);
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    for (m, former) in [
        // 3001 lights come in three uniform windows, and `longest` is of a window's part
        // of a list: a tile listing all 1024 of one window lists more than 1024 in all.
        (LightingMethod::DeferredTiled, 1023),
        (LightingMethod::DeferredClustered, 256),
    ] {
        // The first frame measures what the lists need (past the pool's starting size
        // for clusters: its overflowing lists fall back, as the test above shows).
        render(&mut r, &scene, m, 160, 90);
        let (_, stats) = render(&mut r, &scene, m, 160, 90);
        let lists = stats.light_lists.expect("list stats");
        eprintln!("crowded: {}: {lists:?}", m.name());
        assert_eq!(lists.overflowing, Some(0), "{}: {lists:?}", m.name());
        assert_eq!(lists.measured_frames_ago, Some(0));
        assert!(
            lists.longest.unwrap() > former,
            "{}: the longest list ({:?}) fits the former capacity {former}: no test",
            m.name(),
            lists.longest
        );
    }
}

/// Lights as `make_arena.py N` places them (its generator, seed 1): colour, then
/// position over the 64 m floor, range 5 m.
fn arena_lights(n: usize) -> Vec<SceneLight> {
    let mut s = 1u32;
    let mut rnd = || {
        s = s.wrapping_mul(1664525).wrapping_add(1013904223);
        s as f32 / 2f32.powi(32)
    };
    (0..n)
        .map(|_| {
            let c = Vec3::new(0.3 + 0.7 * rnd(), 0.3 + 0.7 * rnd(), 0.3 + 0.7 * rnd());
            let p = Vec3::new(
                -32.0 + 64.0 * rnd(),
                0.3 + 1.7 * rnd(),
                -32.0 + 64.0 * rnd(),
            );
            point(p, c, 20.0, 5.0)
        })
        .collect()
}

/// 8192 arena lights (issue 24 item 5): tiled and clustered lose no light against
/// deferred-naive, the brute force over every light (the same useful evaluations and
/// image), with no overflowing list and far fewer evaluations.
#[test]
fn no_light_is_lost_at_8192_lights() {
    let mut scene = arena(0);
    scene.lights = arena_lights(8192);
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let (reference, naive) = render(&mut r, &scene, LightingMethod::DeferredNaive, W, H);
    assert!(luma(&reference).0 > 5.0, "the reference image is black");
    for m in [
        LightingMethod::DeferredTiled,
        LightingMethod::DeferredClustered,
    ] {
        let (img, stats) = render(&mut r, &scene, m, W, H);
        let lists = stats.light_lists.clone().expect("list stats");
        eprintln!(
            "8192 lights: {}: {} of {} evaluations (naive), {} useful; {lists:?}",
            m.name(),
            stats.light_evaluations.unwrap(),
            naive.light_evaluations.unwrap(),
            stats.useful_light_evaluations.unwrap()
        );
        if let Err(e) = same_image(&reference, &img) {
            save_image(&format!("lights8192_{}", m.name()), &img);
            panic!("{}: {e}", m.name());
        }
        assert_eq!(
            stats.useful_light_evaluations,
            naive.useful_light_evaluations,
            "{}: lost useful light evaluations",
            m.name()
        );
        assert_eq!(lists.overflowing, Some(0), "{}: {lists:?}", m.name());
        assert!(
            stats.light_evaluations.unwrap() * 10 < naive.light_evaluations.unwrap(),
            "{}: the lists barely cull",
            m.name()
        );
    }
}

/// Demand past the pool's starting size: the first frame's lists that do not fit
/// overflow (their pixels loop over every light, so the image is still right) and the
/// stats count them; the pool then grows to what was measured and nothing overflows.
#[test]
fn the_list_pool_grows_to_what_a_frame_needed() {
    let mut scene = plane_scene(
        Material::default(),
        LightKind::Point {
            color: Vec3::ONE,
            intensity: 1.0,
            range: 2.0,
            radius: 0.0,
        },
        Mat4::from_translation(Vec3::new(0.0, 0.5, 0.0)),
    );
    // 2000 lights that each reach the whole view: 2000 entries in every list, past the
    // 1024 a tile and 256 a cluster start with.
    for i in 0..2000 {
        let a = i as f32 * 2.399;
        scene.lights.push(point(
            Vec3::new(3.0 * a.cos(), 1.0 + (i % 7) as f32 * 0.1, 3.0 * a.sin()),
            Vec3::new(0.004, 0.003, 0.002),
            1.0,
            100.0,
        ));
    }
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let (reference, naive) = render(&mut r, &scene, LightingMethod::DeferredNaive, 160, 90);
    assert!(luma(&reference).0 > 5.0, "the reference image is black");
    for m in [
        LightingMethod::DeferredTiled,
        LightingMethod::DeferredClustered,
    ] {
        let mut r = HeadlessRenderer::new(&ctx);
        let (first_img, first) = render(&mut r, &scene, m, 160, 90);
        let (img, then) = render(&mut r, &scene, m, 160, 90);
        let (a, b) = (
            first.light_lists.clone().unwrap(),
            then.light_lists.clone().unwrap(),
        );
        eprintln!("pool growth: {}: {a:?} then {b:?}", m.name());
        assert!(a.overflowing.unwrap() > 0, "{}: {a:?}", m.name());
        assert!(a.entries_needed.unwrap() > a.pool_entries, "{a:?}");
        assert_eq!(b.overflowing, Some(0), "{}: {b:?}", m.name());
        assert!(b.pool_entries >= b.entries_needed.unwrap(), "{b:?}");
        for (img, stats) in [(&first_img, &first), (&img, &then)] {
            if let Err(e) = same_image(&reference, img) {
                save_image(&format!("pool_growth_{}", m.name()), img);
                panic!("{}: {e}", m.name());
            }
            assert_eq!(
                stats.useful_light_evaluations,
                naive.useful_light_evaluations,
                "{}",
                m.name()
            );
        }
    }
}

/// The frame-specialised lighting shaders (uniform light table, point lights only)
/// against the general ones: the same arena plus lights that reach no visible surface
/// (1,000 more, over the uniform table's capacity; one spot) must look the same.
#[test]
fn specialised_shaders_match_the_general_ones() {
    let base = arena(256);
    let mut over_capacity = base.clone();
    for k in 0..1000 {
        let p = Vec3::new((k % 40) as f32 - 20.0, -500.0, (k / 40) as f32 - 12.0);
        over_capacity.lights.push(point(p, Vec3::ONE, 1.0, 1.0));
    }
    let mut with_spot = base.clone();
    with_spot.lights.push(SceneLight {
        name: "far spot".into(),
        kind: LightKind::Spot {
            color: Vec3::ONE,
            intensity: 1.0,
            range: 1.0,
            radius: 0.0,
            inner_angle: 0.2,
            outer_angle: 0.4,
        },
        world: Mat4::from_translation(Vec3::new(0.0, -500.0, 0.0)),
    });
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    for m in [
        LightingMethod::DeferredNaive,
        LightingMethod::DeferredClustered,
    ] {
        let (reference, stats) = render(&mut r, &base, m, W, H);
        let has = |stats: &lamplight::render::FrameStats, s: &str| {
            stats
                .shader_specialisations
                .iter()
                .any(|x| x.starts_with(s))
        };
        assert!(
            has(&stats, "LIGHT_UBO") && has(&stats, "POINT_LIGHTS_ONLY"),
            "{stats:?}"
        );
        let (mean, _) = luma(&reference);
        assert!(mean > 5.0, "{}: black reference", m.name());
        for (name, scene, ubo, points) in [
            ("over capacity", &over_capacity, false, true),
            ("with a spot", &with_spot, true, false),
        ] {
            let (img, stats) = render(&mut r, scene, m, W, H);
            assert_eq!(
                has(&stats, "LIGHT_UBO"),
                ubo,
                "{name}: {:?}",
                stats.shader_specialisations
            );
            assert_eq!(has(&stats, "POINT_LIGHTS_ONLY"), points, "{name}");
            if let Err(e) = same_image(&reference, &img) {
                save_image(&format!("specialised_{}_{name}", m.name()), &img);
                panic!("{} {name}: {e}", m.name());
            }
        }
    }
}

#[test]
fn sixty_five_thousand_lights_render() {
    let mut scene = arena(0);
    let mut s = 12345u32;
    let mut rnd = || {
        s = s.wrapping_mul(1664525).wrapping_add(1013904223);
        s as f32 / u32::MAX as f32
    };
    for _ in 0..65536 {
        let p = Vec3::new(
            -32.0 + 64.0 * rnd(),
            0.3 + 1.7 * rnd(),
            -32.0 + 64.0 * rnd(),
        );
        scene
            .lights
            .push(point(p, Vec3::new(rnd(), rnd(), rnd()), 0.3, 1.0));
    }
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let mut images = Vec::new();
    for m in methods() {
        let (img, stats) = render(&mut r, &scene, m, 160, 90);
        assert_eq!(stats.lights, 65536);
        let (mean, sd) = luma(&img);
        assert!(
            mean > 10.0 && sd > 5.0,
            "{}: 65,536 lights gave an empty image ({mean:.1}, {sd:.1})",
            m.name()
        );
        images.push(img);
    }
    for (k, img) in images.iter().enumerate() {
        save_image(&format!("lights65536_{k}"), img);
    }
    for pair in images.windows(2) {
        let (worst, n) = diff(&pair[0], &pair[1]);
        assert!(
            worst <= 2,
            "methods disagree with 65,536 lights: {worst}/255 over {n} px"
        );
    }
}

/// Tile and cluster lists hold 16-bit light indices: a light past index 65,535 must
/// still light its pixels (its lists overflow to every light), not vanish.
#[test]
fn lights_past_sixteen_bit_list_indices_still_light() {
    let mut scene = arena(0);
    // 65,536 lights out of sight under the floor, listed nowhere.
    for k in 0..65536 {
        let p = Vec3::new(
            -32.0 + (k % 256) as f32 * 0.25,
            -50.0,
            -32.0 + (k / 256) as f32 * 0.25,
        );
        scene.lights.push(point(p, Vec3::ONE, 1.0, 0.5));
    }
    let dark = scene.clone();
    // Index 65,536: the only light the camera sees.
    scene.lights.push(point(
        Vec3::new(0.0, 2.0, 0.0),
        Vec3::new(1.0, 0.8, 0.6),
        400.0,
        30.0,
    ));
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let (unlit, _) = render(&mut r, &dark, LightingMethod::DeferredNaive, 64, 36);
    let (reference, _) = render(&mut r, &scene, LightingMethod::DeferredNaive, 64, 36);
    let gain = luma(&reference).0 - luma(&unlit).0;
    assert!(
        gain > 5.0,
        "the light past index 65,535 adds only {gain:.1} to the mean"
    );
    for m in [
        LightingMethod::DeferredTiled,
        LightingMethod::DeferredClustered,
    ] {
        let (img, stats) = render(&mut r, &scene, m, 64, 36);
        assert_eq!(stats.lights, 65537);
        if let Err(e) = same_image(&reference, &img) {
            save_image(&format!("lights65537_{}", m.name()), &img);
            panic!("{}: {e}", m.name());
        }
    }
}

#[test]
fn heatmap_shows_fewer_evaluations_with_culling() {
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let scene = arena(256);
    let mut heat = |m: LightingMethod| {
        let frame = FrameData::from_scene(
            &scene,
            W,
            H,
            ViewSettings {
                lighting: m,
                debug_view: DebugView::LightHeatmap,
                ..Default::default()
            },
        );
        let stats = r.render(&frame).unwrap();
        assert!(stats.pass("tonemap").unwrap().ran && !stats.pass("debug_view").unwrap().ran);
        let img = r.read_image().unwrap();
        save_image(&format!("heatmap_{}", m.name()), &img);
        img
    };
    let naive = heat(LightingMethod::DeferredNaive);
    let tiled = heat(LightingMethod::DeferredTiled);
    // 256 lights per pixel saturates to white; tiles see a few lights (dark/blue).
    let floor = (W / 2, H - 4);
    let (n, t) = (
        naive.get_pixel(floor.0, floor.1),
        tiled.get_pixel(floor.0, floor.1),
    );
    assert!(n[0] > 240 && n[1] > 240 && n[2] > 240, "naive heat {n:?}");
    assert!(
        (t[0] as u32 + t[1] as u32 + t[2] as u32) < 600 && t != n,
        "tiled heat {t:?}"
    );
    assert_eq!(
        naive.get_pixel(W / 2, 2).0,
        [0, 0, 0, 255],
        "sky evaluates no lights"
    );
}

#[test]
fn forward_methods_skip_the_gbuffer_unless_a_gbuffer_view_is_shown() {
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let scene = arena(64);
    for m in LightingMethod::ALL
        .into_iter()
        .filter(|m| !m.is_deferred() && implemented(*m))
    {
        let frame = |debug_view| {
            FrameData::from_scene(
                &scene,
                W,
                H,
                ViewSettings {
                    lighting: m,
                    debug_view,
                    ..Default::default()
                },
            )
        };
        for view in [DebugView::Final, DebugView::LightHeatmap] {
            let stats = r.render(&frame(view)).unwrap();
            let gbuffer = stats.pass("gbuffer").unwrap();
            assert!(!gbuffer.ran, "{}: {:?}", m.name(), stats.passes);
            let reason = gbuffer.reason.as_deref().unwrap();
            assert!(
                reason.contains(m.name()) && reason.contains("G-buffer debug view"),
                "{reason}"
            );
            assert!(stats.pass("tonemap").unwrap().ran);
        }
        let stats = r.render(&frame(DebugView::Albedo)).unwrap();
        assert!(stats.pass("gbuffer").unwrap().ran, "{:?}", stats.passes);
        let (mean, _) = luma(&r.read_image().unwrap());
        assert!(mean > 5.0, "{}: the albedo view is black", m.name());
    }
}
