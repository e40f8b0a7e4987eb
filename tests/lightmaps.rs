//! Lightmaps at run time, on the real driver: a bake applied by the GPU renderer against
//! live lighting and against the CPU preview `render_lightmapped`, dynamic lights on
//! lightmapped objects, every deferred method, the forward fallback, the ECS path, typed
//! errors, and frames without lightmaps left exactly as they were.

mod common;

use common::{camera_looking_at, gpu, plane, save_image};
use glam::{Mat4, Vec3};
use lamplight::bake::{
    BakeSettings, LightmapError, SceneLightmaps, Selection, bake_to_dir, bicubic, bilinear,
    load_frame_lightmaps, render_lightmapped, render_lightmapped_with,
};
use lamplight::ecs::{RenderOutput, SceneApp};
use lamplight::frame::{FrameData, LightingMethod, LightmapFilter, ViewSettings};
use lamplight::hdr::HdrImage;
use lamplight::render::{FrameStats, HeadlessRenderer};
use lamplight::scene::{LightKind, Material, Scene, SceneInstance, SceneLight};
use std::path::{Path, PathBuf};

const W: u32 = 96;
const H: u32 = 72;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lamplight-lm-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn point(intensity: f32, color: Vec3) -> LightKind {
    LightKind::Point {
        color,
        intensity,
        range: 1000.0,
        radius: 0.0,
    }
}

/// A 4 x 4 rough grey dielectric plane under a white point light (light 0), seen from
/// above so that every pixel shows the plane.
fn plane_scene() -> Scene {
    let mut s = Scene::default();
    let mesh = s.assets.add_mesh(plane(2.0));
    let material = s.assets.add_material(Material {
        base_color: [0.8, 0.8, 0.8, 1.0],
        metallic: 0.0,
        roughness: 1.0,
        ..Material::default()
    });
    s.instances.push(SceneInstance {
        name: "floor".into(),
        mesh,
        material,
        world: Mat4::IDENTITY,
    });
    s.lights.push(SceneLight {
        name: "bulb".into(),
        kind: point(2.0, Vec3::ONE),
        world: Mat4::from_translation(Vec3::new(0.3, 1.0, -0.2)),
    });
    s.cameras.push(camera_looking_at(
        Vec3::new(0.0, 2.2, 0.9),
        Vec3::new(0.0, 0.0, -0.1),
        45.0,
    ));
    s
}

/// Direct light only (the renderer's live lighting has no bounces), light `baked` baked.
fn bake_scene(scene: &mut Scene, name: &str, baked: &[usize]) -> SceneLightmaps {
    scene.baked_lights = baked.to_vec();
    let dir = tmp(name);
    let settings = BakeSettings {
        texels_per_unit: 16.0,
        samples: 16,
        bounces: 0,
        statics: Selection::All,
        lights: Selection::Extras,
        ..Default::default()
    };
    bake_to_dir(scene, &settings, &dir, None, false).unwrap();
    load_frame_lightmaps(scene, &dir).unwrap()
}

fn view(method: LightingMethod) -> ViewSettings {
    ViewSettings {
        ambient: Vec3::ZERO,
        lighting: method,
        ..Default::default()
    }
}

fn render(r: &mut HeadlessRenderer, frame: &FrameData) -> (HdrImage, FrameStats) {
    r.keep_hdr(true);
    let stats = r.render(frame).unwrap();
    (r.read_hdr().unwrap(), stats)
}

/// Per-pixel agreement: |a - b| <= rel * b + abs in every channel. Returns the share of
/// pixels outside that and the largest relative deviation (where b > 0.01).
fn agreement(a: &HdrImage, b: &HdrImage, rel: f32, abs: f32) -> (f64, f32) {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let mut bad = 0usize;
    let mut worst = 0.0f32;
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        let mut fail = false;
        for k in 0..3 {
            let d = (p[k] - q[k]).abs();
            fail |= !p[k].is_finite() || d > rel * q[k].abs() + abs;
            if q[k] > 0.01 {
                worst = worst.max(d / q[k]);
            }
        }
        bad += fail as usize;
    }
    (bad as f64 / a.pixels.len() as f64, worst)
}

/// The bake stores irradiance for a Lambertian `diffuse_color / pi`; the live BRDF is
/// `(1 - F) diffuse_color / pi + F D V`. For this rough (roughness 1) dielectric D is
/// 1/pi and F is Schlick's from 0.04, so live is ~4% below Lambert in diffuse and ~1.5%
/// above it in specular at these angles (measured: the lightmapped image is 2.5% brighter
/// on average, worst pixel 2.8%); F grows towards grazing view. Add the bilinear
/// interpolation of a 1/16-unit texel grid and the f16 atlas (~0.1%): 8%.
const LIVE_REL: f32 = 0.08;
const LIVE_ABS: f32 = 2e-3;

#[test]
fn lightmapped_plane_matches_live_lighting_and_the_cpu_preview() {
    let ctx = gpu();
    let mut scene = plane_scene();
    let lm = bake_scene(&mut scene, "plane", &[0]);
    let live_frame = FrameData::from_scene(&scene, W, H, view(LightingMethod::DeferredNaive));
    let lm_frame = lm.apply(live_frame.clone());
    assert!(lm_frame.lights[0].baked && lm_frame.instances[0].lightmap == Some(0));

    let mut r = HeadlessRenderer::new(&ctx);
    let (live, live_stats) = render(&mut r, &live_frame);
    let (baked, stats) = render(&mut r, &lm_frame);
    save_image("lightmaps_plane_live", &live.to_display(1.0));
    save_image("lightmaps_plane_baked", &baked.to_display(1.0));
    assert_eq!(stats.method, "deferred-naive", "{}", stats.method_reason);
    assert!(stats.pass("gbuffer_baked").unwrap().ran);
    assert_eq!(stats.gbuffer_bytes_per_pixel, 22);
    assert_eq!(live_stats.gbuffer_bytes_per_pixel, 14);
    assert_eq!(stats.draws, 1);
    assert_eq!(stats.triangles, 2);

    let (bad, worst) = agreement(&baked, &live, LIVE_REL, LIVE_ABS);
    eprintln!("lightmapped vs live: {bad:.4} of pixels outside, worst relative {worst:.4}");
    assert_eq!(bad, 0.0, "worst relative deviation {worst}");
    // On average Lambert exceeds live's (1 - F) diffuse + specular by a few percent.
    let sum = |i: &HdrImage| i.pixels.iter().map(|p| p[0] as f64).sum::<f64>();
    let ratio = sum(&baked) / sum(&live);
    eprintln!("mean ratio lightmapped / live {ratio:.4}");
    assert!((1.0..1.05).contains(&ratio), "{ratio}");

    // Wrong images fail the same comparator: the baked light added again on top of the
    // lightmap (double-lit), and the lightmap's light lost while the baked light is
    // skipped (an all-zero atlas: black).
    let mut double = lm_frame.clone();
    let mut lights = (*double.lights).clone();
    lights[0].baked = false;
    double.lights = std::sync::Arc::new(lights);
    double.lights_generation = lamplight::frame::next_generation();
    let (double_img, _) = render(&mut r, &double);
    let (bad_double, _) = agreement(&double_img, &live, LIVE_REL, LIVE_ABS);
    eprintln!("double-lit: {bad_double:.4} of pixels outside");
    assert!(bad_double > 0.9, "a double-lit image passed ({bad_double})");
    let mut zero = (*lm.lightmaps).clone();
    for a in &mut zero.atlases {
        a.texels.iter_mut().for_each(|t| *t = [0.0; 4]);
    }
    zero.generation = lamplight::frame::next_generation();
    let lost = SceneLightmaps {
        lightmaps: std::sync::Arc::new(zero),
        ..lm.clone()
    };
    let (black, _) = render(&mut r, &lost.apply(live_frame.clone()));
    let (bad_black, _) = agreement(&black, &live, LIVE_REL, LIVE_ABS);
    eprintln!("lightmap light lost: {bad_black:.4} of pixels outside");
    assert!(bad_black > 0.9, "an unlit image passed ({bad_black})");
    // An instance without a lightmap is lit live by every light, baked ones included.
    let mut unmapped = lm_frame.clone();
    let mut instances = (*unmapped.instances).clone();
    instances[0].lightmap = None;
    unmapped.instances = std::sync::Arc::new(instances);
    unmapped.instances_generation = lamplight::frame::next_generation();
    let (unmapped_img, _) = render(&mut r, &unmapped);
    assert_eq!(unmapped_img.pixels, live.pixels);
    assert_eq!(stats.lightmapped_instances, 1);
    assert!(stats.lightmaps_ignored.is_empty());

    // An entry the lightmaps do not hold: lit live too, and the stats say why.
    let mut missing = lm_frame.clone();
    let mut instances = (*missing.instances).clone();
    instances[0].lightmap = Some(999);
    missing.instances = std::sync::Arc::new(instances);
    missing.instances_generation = lamplight::frame::next_generation();
    let (missing_img, missing_stats) = render(&mut r, &missing);
    assert_eq!(missing_img.pixels, live.pixels);
    assert_eq!(missing_stats.lightmapped_instances, 0);
    let ignored = &missing_stats.lightmaps_ignored;
    assert_eq!(
        (ignored.len(), ignored[0].instance, ignored[0].entry),
        (1, 0, 999)
    );
    assert!(
        ignored[0]
            .reason
            .contains("no lightmap entry 999: the lightmaps hold 1"),
        "{}",
        ignored[0].reason
    );

    // The CPU preview of the same bake: same bilinear lookup, so only the f16 atlas and
    // the G-buffer's 8-bit albedo separate them (albedo 0.8 rounds to within 0.3%).
    let maps = lamplight::bake::Lightmaps::load(&tmp_dir("plane")).unwrap();
    let cpu = render_lightmapped(&scene, &lm_frame, &maps);
    let (bad_cpu, worst_cpu) = agreement(&baked, &cpu, 0.01, 1e-3);
    eprintln!("GPU vs CPU preview: {bad_cpu:.4} outside 1%, worst relative {worst_cpu:.4}");
    assert_eq!(bad_cpu, 0.0, "worst {worst_cpu}");
    let (bad_cpu_live, _) = agreement(&live, &cpu, 0.01, 1e-3);
    assert!(
        bad_cpu_live > 0.3,
        "the 1% comparator passes the live image"
    );
}

/// The directory `tmp(name)` made by this process (without clearing it).
fn tmp_dir(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("lamplight-lm-{name}-{}", std::process::id()))
}

#[test]
fn dynamic_lights_still_light_lightmapped_objects() {
    let ctx = gpu();
    let mut scene = plane_scene();
    // Light 1 is dynamic: a reddish light off to the side, not in the bake.
    scene.lights.push(SceneLight {
        name: "dynamic".into(),
        kind: point(1.5, Vec3::new(1.0, 0.3, 0.2)),
        world: Mat4::from_translation(Vec3::new(-0.8, 0.6, 0.4)),
    });
    let lm = bake_scene(&mut scene, "dynamic", &[0]);
    assert_eq!(lm.baked_lights, vec![0]);
    let mut r = HeadlessRenderer::new(&ctx);
    for method in [
        LightingMethod::DeferredNaive,
        LightingMethod::DeferredTiled,
        LightingMethod::DeferredClustered,
        LightingMethod::DeferredVolumes,
    ] {
        let live_frame = FrameData::from_scene(&scene, W, H, view(method));
        let lm_frame = lm.apply(live_frame.clone());
        assert!(lm_frame.lights[0].baked && !lm_frame.lights[1].baked);
        let (live, _) = render(&mut r, &live_frame);
        let (baked, stats) = render(&mut r, &lm_frame);
        assert_eq!(stats.method, method.name());
        save_image(
            &format!("lightmaps_dynamic_{}", method.name()),
            &baked.to_display(1.0),
        );
        let (bad, worst) = agreement(&baked, &live, LIVE_REL, LIVE_ABS);
        eprintln!("{}: {bad:.4} outside, worst {worst:.4}", method.name());
        assert_eq!(bad, 0.0, "{}: worst {worst}", method.name());
        // Without the dynamic light the comparator fails: it does add its light.
        let mut only_baked = lm_frame.clone();
        only_baked.lights = std::sync::Arc::new(lm_frame.lights[..1].to_vec());
        only_baked.lights_generation = lamplight::frame::next_generation();
        let (dark, _) = render(&mut r, &only_baked);
        let (bad_dark, _) = agreement(&dark, &live, LIVE_REL, LIVE_ABS);
        assert!(bad_dark > 0.5, "{}: {bad_dark}", method.name());
    }
}

#[test]
fn forward_methods_fall_back_to_deferred_with_lightmaps() {
    let ctx = gpu();
    let mut scene = plane_scene();
    let lm = bake_scene(&mut scene, "forward", &[0]);
    let mut r = HeadlessRenderer::new(&ctx);
    let reference = render(
        &mut r,
        &lm.apply(FrameData::from_scene(
            &scene,
            W,
            H,
            view(LightingMethod::DeferredClustered),
        )),
    )
    .0;
    for method in [
        LightingMethod::ForwardNaive,
        LightingMethod::ForwardLists,
        LightingMethod::ForwardMultipass,
    ] {
        let frame = lm.apply(FrameData::from_scene(&scene, W, H, view(method)));
        let (img, stats) = render(&mut r, &frame);
        assert_eq!(stats.method, "deferred-clustered");
        assert!(
            stats.method_reason.contains("does not read lightmaps"),
            "{}",
            stats.method_reason
        );
        assert_eq!(img.pixels, reference.pixels, "{}", method.name());
    }
}

#[test]
fn no_lightmaps_renders_exactly_as_before_and_says_the_baked_target_was_skipped() {
    let ctx = gpu();
    let mut scene = plane_scene();
    let lm = bake_scene(&mut scene, "none", &[0]);
    let plain = FrameData::from_scene(&scene, W, H, view(LightingMethod::Auto));
    let mut fresh = HeadlessRenderer::new(&ctx);
    let (a, stats) = render(&mut fresh, &plain);
    let skip = stats.pass("gbuffer_baked").unwrap();
    assert!(!skip.ran);
    assert!(
        skip.reason.as_deref().unwrap().contains("no lightmaps"),
        "{skip:?}"
    );
    assert_eq!(stats.gbuffer_bytes_per_pixel, 14);
    // A renderer that drew lightmaps before draws the plain frame bit for bit as a fresh one.
    let mut used = HeadlessRenderer::new(&ctx);
    let (with, _) = render(&mut used, &lm.apply(plain.clone()));
    assert_ne!(with.pixels, a.pixels);
    let (b, stats_b) = render(&mut used, &plain);
    assert_eq!(a.pixels, b.pixels);
    assert_eq!(fresh.read_image().unwrap(), used.read_image().unwrap());
    assert!(!stats_b.pass("gbuffer_baked").unwrap().ran);
}

#[test]
fn ecs_lightmapped_component_renders_as_the_frame_path() {
    let ctx = gpu();
    let mut scene = plane_scene();
    let lm = bake_scene(&mut scene, "ecs", &[0]);
    let mut r = HeadlessRenderer::new(&ctx);
    let settings = view(LightingMethod::DeferredNaive);
    r.render(&lm.apply(FrameData::from_scene(&scene, W, H, settings)))
        .unwrap();
    let expected = r.read_image().unwrap();
    r.render(&FrameData::from_scene(&scene, W, H, settings))
        .unwrap();
    let expected_live = r.read_image().unwrap();

    let mut app = SceneApp::new(&scene, W, H);
    app.set_view_settings(settings);
    app.set_output(RenderOutput::Headless(Box::new(HeadlessRenderer::new(
        &ctx,
    ))));
    let image = |app: &mut SceneApp| match app.output_mut().as_deref() {
        Some(RenderOutput::Headless(h)) => h.read_image().unwrap(),
        _ => unreachable!(),
    };
    app.set_lightmaps(Some(&lm));
    app.update();
    let f = app.frame().unwrap();
    assert_eq!(f.instances[0].lightmap, Some(0));
    assert!(f.lights[0].baked);
    assert_eq!(image(&mut app), expected);
    // Taking the lightmaps away again lights the plane live.
    app.set_lightmaps(None);
    app.update();
    let f = app.frame().unwrap();
    assert!(f.lightmaps.is_none() && f.instances[0].lightmap.is_none() && !f.lights[0].baked);
    assert_eq!(image(&mut app), expected_live);
}

#[test]
fn bicubic_filter_matches_the_cpu_bicubic_and_differs_from_bilinear() {
    let ctx = gpu();
    let mut scene = plane_scene();
    // Coarse texels (1/3 unit) under a near light: the filters visibly differ.
    scene.lights[0].world = Mat4::from_translation(Vec3::new(0.3, 0.4, -0.2));
    scene.baked_lights = vec![0];
    let dir = tmp("bicubic");
    let settings = BakeSettings {
        texels_per_unit: 3.0,
        samples: 16,
        bounces: 0,
        statics: Selection::All,
        ..Default::default()
    };
    bake_to_dir(&scene, &settings, &dir, None, false).unwrap();
    let bilinear_lm = load_frame_lightmaps(&scene, &dir).unwrap();
    let bicubic_lm = bilinear_lm.clone().with_filter(LightmapFilter::Bicubic);
    let frame = FrameData::from_scene(&scene, W, H, view(LightingMethod::DeferredNaive));
    let mut r = HeadlessRenderer::new(&ctx);
    let (gpu_cubic, _) = render(&mut r, &bicubic_lm.apply(frame.clone()));
    let (gpu_linear, _) = render(&mut r, &bilinear_lm.apply(frame.clone()));
    save_image("lightmaps_bicubic", &gpu_cubic.to_display(1.0));
    save_image("lightmaps_bilinear", &gpu_linear.to_display(1.0));
    let maps = lamplight::bake::Lightmaps::load(&dir).unwrap();
    let lm_frame = bicubic_lm.apply(frame);
    let cpu_cubic = render_lightmapped_with(&scene, &lm_frame, &maps, bicubic);
    let cpu_linear = render_lightmapped_with(&scene, &lm_frame, &maps, bilinear);
    let (bad, worst) = agreement(&gpu_cubic, &cpu_cubic, 0.01, 1e-3);
    eprintln!("bicubic GPU vs CPU: {bad:.4} outside 1%, worst {worst:.4}");
    assert_eq!(bad, 0.0, "worst {worst}");
    let (bad_lin, worst_lin) = agreement(&gpu_linear, &cpu_linear, 0.01, 1e-3);
    assert_eq!(bad_lin, 0.0, "worst {worst_lin}");
    // The comparator tells the filters apart.
    let (bad_mixed, _) = agreement(&gpu_linear, &cpu_cubic, 0.01, 1e-3);
    eprintln!("bilinear GPU vs bicubic CPU: {bad_mixed:.4} outside 1%");
    assert!(bad_mixed > 0.2, "{bad_mixed}");
}

fn cornell() -> Scene {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/scenes/cornell_box.gltf"
    );
    lamplight::scene::load_gltf(Path::new(path)).unwrap()
}

#[test]
fn cornell_box_with_its_bake_matches_the_cpu_preview() {
    let ctx = gpu();
    let scene = cornell();
    let dir = tmp("cornell");
    let settings = BakeSettings {
        texels_per_unit: 64.0,
        samples: 32,
        bounces: 2,
        ..Default::default()
    };
    bake_to_dir(&scene, &settings, &dir, None, false).unwrap();
    let lm = load_frame_lightmaps(&scene, &dir).unwrap();
    assert_eq!(
        lm.entry_of_instance.iter().flatten().count(),
        scene.instances.len()
    );
    let frame = lm.apply(FrameData::from_scene(
        &scene,
        128,
        128,
        view(LightingMethod::Auto),
    ));
    let mut r = HeadlessRenderer::new(&ctx);
    let (gpu_img, stats) = render(&mut r, &frame);
    save_image("lightmaps_cornell_gpu", &r.read_image().unwrap());
    let maps = lamplight::bake::Lightmaps::load(&dir).unwrap();
    let cpu = render_lightmapped(&scene, &frame, &maps);
    save_image("lightmaps_cornell_cpu", &cpu.to_display(1.0));
    assert!(stats.pass("gbuffer_baked").unwrap().ran);
    // Rasterised and ray-cast silhouettes differ along edges; elsewhere they agree to the
    // f16 atlas and 8-bit albedo (1%).
    let (bad, worst) = agreement(&gpu_img, &cpu, 0.01, 2e-3);
    eprintln!("Cornell GPU vs CPU: {bad:.4} of pixels outside 1%, worst {worst:.3}");
    assert!(bad < 0.03, "{bad}");
    let relmse = lamplight::metrics::relmse(&gpu_img, &cpu).unwrap().value;
    eprintln!("Cornell GPU vs CPU relMSE {relmse:.5}");
    assert!(relmse < 0.01, "relMSE {relmse}");
    // Looks right: the red wall (left) is red, the green wall (right) green, the middle lit.
    let px = |x: u32, y: u32| gpu_img.pixels[(y * 128 + x) as usize];
    let (left, right, back) = (px(10, 64), px(117, 64), px(64, 40));
    assert!(left[0] > 2.0 * left[1], "left wall {left:?}");
    assert!(right[1] > 2.0 * right[0], "right wall {right:?}");
    assert!(back[0] > 0.05 && back[1] > 0.05, "back wall {back:?}");
    // The same comparator fails the unlit (no lightmaps, no lights) frame.
    let (dark, _) = render(
        &mut r,
        &FrameData::from_scene(&scene, 128, 128, view(LightingMethod::Auto)),
    );
    let (bad_dark, _) = agreement(&dark, &cpu, 0.01, 2e-3);
    assert!(bad_dark > 0.5, "{bad_dark}");
}

#[test]
fn bad_lightmaps_are_typed_errors() {
    let mut scene = plane_scene();
    match load_frame_lightmaps(&scene, Path::new("/nonexistent/lamplight-bake")) {
        Err(LightmapError::Load(e)) => eprintln!("{e}"),
        other => panic!("expected a load error, got {other:?}"),
    }
    let dir = tmp("mismatch");
    scene.baked_lights = vec![0];
    let settings = BakeSettings {
        texels_per_unit: 4.0,
        samples: 1,
        bounces: 0,
        statics: Selection::All,
        ..Default::default()
    };
    bake_to_dir(&scene, &settings, &dir, None, false).unwrap();
    assert!(load_frame_lightmaps(&scene, &dir).is_ok());
    // The same bake applied to a changed scene (the light moved).
    let mut moved = scene.clone();
    moved.lights[0].world = Mat4::from_translation(Vec3::new(0.0, 3.0, 0.0));
    match load_frame_lightmaps(&moved, &dir) {
        Err(e @ LightmapError::SceneMismatch { .. }) => {
            assert!(e.to_string().contains("bake again"), "{e}")
        }
        other => panic!("expected a scene mismatch, got {other:?}"),
    }
    // A damaged manifest.
    std::fs::write(dir.join("manifest.json"), b"{ not json").unwrap();
    assert!(matches!(
        load_frame_lightmaps(&scene, &dir),
        Err(LightmapError::Load(_))
    ));
}

#[test]
fn render_command_takes_lightmaps_and_reports_bad_ones() {
    let bin = env!("CARGO_BIN_EXE_lamplight");
    let scene = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/scenes/cornell_box.gltf"
    );
    let dir = tmp("cli");
    let ok = std::process::Command::new(bin)
        .args([
            "bake",
            scene,
            "--quiet",
            "--samples",
            "4",
            "--bounces",
            "1",
            "--out",
        ])
        .arg(&dir)
        .status()
        .unwrap();
    assert!(ok.success());
    let out = dir.join("frame.png");
    let stats = dir.join("stats.json");
    let run = std::process::Command::new(bin)
        .args(["render", scene, "--size", "64x64", "--lightmaps"])
        .arg(&dir)
        .arg("--out")
        .arg(&out)
        .arg("--stats")
        .arg(&stats)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
    assert_eq!(s["gbuffer_bytes_per_pixel"], 22);
    assert_eq!(s["lightmapped_instances"], 8);

    // The demo shows the same scene from its bake.
    let demo_png = dir.join("demo.png");
    let demo = std::process::Command::new(bin)
        .args([
            "demo",
            "--headless",
            "--scene",
            scene,
            "--size",
            "64x64",
            "--frames",
            "2",
            "--lightmaps",
        ])
        .arg(&dir)
        .arg("--out")
        .arg(&demo_png)
        .output()
        .unwrap();
    assert!(
        demo.status.success(),
        "{}",
        String::from_utf8_lossy(&demo.stderr)
    );
    assert!(String::from_utf8_lossy(&demo.stdout).contains("with the lightmaps of"));
    let img = image::open(&demo_png).unwrap().to_rgb8();
    let mean = img
        .pixels()
        .map(|p| p.0.iter().map(|&c| c as f64).sum::<f64>())
        .sum::<f64>()
        / (3.0 * img.pixels().len() as f64);
    assert!(
        mean > 10.0,
        "the demo's lightmapped frame is dark: mean {mean:.1}"
    );
    // Lightmaps need the scene they were baked from; the arena brings its own lights.
    for args in [
        &["demo", "--headless", "--lightmaps", "x"][..],
        &["demo", "--headless", "--scene", scene, "--lights", "3"][..],
    ] {
        let o = std::process::Command::new(bin).args(args).output().unwrap();
        assert!(!o.status.success(), "{args:?} should be refused");
    }
    let bad = std::process::Command::new(bin)
        .args([
            "render",
            scene,
            "--size",
            "64x64",
            "--lightmaps",
            "/nonexistent/dir",
            "--out",
        ])
        .arg(dir.join("bad.png"))
        .output()
        .unwrap();
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("manifest.json"), "{err}");
}
