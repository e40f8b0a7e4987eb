//! Reflection probes captured at run time (issue #19 part 2), on the real renderer and
//! the closed reflection room (`assets/scenes/reflection_room.gltf`, a box probe at its
//! centre): the capture sees the room and not the sky, parallax correction lowers the
//! error against the ray-traced reference, frames without probes build no probe code
//! and say why, the capture policy, and bad probes rejected by name. Every check is also
//! run on a wrong image (or frame) and shown to fail there.

mod common;

use common::*;
use glam::Vec3;
use lamplight::environment::Environment;
use lamplight::frame::{Exposure, FrameData, ViewSettings};
use lamplight::hdr::HdrImage;
use lamplight::probes::{ProbeError, ProbeUpdate, ReflectionProbe};
use lamplight::render::{FrameStats, HeadlessRenderer};
use lamplight::scene::Scene;
use std::path::Path;
use std::sync::Arc;

const W: u32 = 160;
const H: u32 = 90;
/// EV100 0, as BENCHMARKS's reflection commands use.
const EXPOSURE: f32 = 1.0 / 1.2;

fn asset(p: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn room() -> Scene {
    let scene = lamplight::scene::load_gltf(&asset("assets/scenes/reflection_room.gltf")).unwrap();
    assert_eq!(scene.probes.len(), 1, "the closed room has its probe");
    scene
}

fn sky() -> Arc<Environment> {
    Arc::new(Environment::load(&asset("assets/env/sky.hdr"), 1.0).unwrap())
}

fn frame(scene: &Scene, env: bool) -> FrameData {
    let settings = ViewSettings {
        exposure: Exposure::Manual(1.0),
        ..ViewSettings::default()
    };
    FrameData::from_scene(scene, W, H, settings).with_environment(env.then(sky))
}

fn render(r: &mut HeadlessRenderer, f: &FrameData, name: &str) -> (HdrImage, FrameStats) {
    r.keep_hdr(true);
    let stats = r.render(f).unwrap();
    save_image(name, &r.read_image().unwrap());
    let hdr = r.read_hdr().unwrap();
    assert!(
        hdr.pixels.iter().flatten().all(|c| c.is_finite()),
        "{name}: a non-finite pixel"
    );
    (hdr, stats)
}

fn mean_luminance(img: &HdrImage) -> f32 {
    let n = img.pixels.len() as f32;
    img.pixels
        .iter()
        .map(|c| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2])
        .sum::<f32>()
        / n
}

/// Without lights, a closed room lit only by the sky is dark inside: the probe's capture
/// sees walls (no sky to reflect, no sky visibility for the diffuse light). The same
/// check fails on the frame lit by the infinitely distant environment alone, whose sky
/// leaks through the walls.
#[test]
fn capture_sees_the_room_not_the_sky() {
    let mut scene = room();
    scene.lights.clear();
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let (probed, stats) = render(&mut r, &frame(&scene, true), "probes_dark_room");
    assert!(stats.probes.enabled, "{:?}", stats.probes);
    assert!(stats.probes.probes[0].captured);
    let mut no_probe = scene.clone();
    no_probe.probes.clear();
    let (leaky, _) = render(&mut r, &frame(&no_probe, true), "probes_dark_room_env_only");
    let (p, l) = (mean_luminance(&probed), mean_luminance(&leaky));
    eprintln!("mean luminance, no lights: probe {p}, environment only {l}");
    let dark = |v: f32| v < 0.02 * l.max(1e-3);
    assert!(dark(p), "the probed room is lit by the sky: {p} vs {l}");
    assert!(!dark(l), "the check does not fail on the leaking frame");
    // In the open room (no ceiling, and no probe of its own) a probe does see the sky.
    let mut open =
        lamplight::scene::load_gltf(&asset("assets/scenes/reflection_room_open.gltf")).unwrap();
    open.lights.clear();
    open.probes = room().probes;
    let (open_probed, _) = render(&mut r, &frame(&open, true), "probes_open_room");
    let o = mean_luminance(&open_probed);
    assert!(!dark(o), "the probe in the open room sees no sky: {o}");
}

/// Against the CPU reference with ray-traced reflections (160x90, 16 spp): the
/// parallax-corrected probe is closer than the same probe read as an infinitely distant
/// cube, which is closer than the environment alone; the bound fails on the latter.
#[test]
fn parallax_correction_lowers_the_error_against_the_reference() {
    let scene = room();
    let f = frame(&scene, true);
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let (parallax, _) = render(&mut r, &f, "probes_parallax");
    let mut inf = scene.clone();
    inf.probes.iter_mut().for_each(|p| p.parallax = false);
    let (infinite, _) = render(&mut r, &frame(&inf, true), "probes_infinite");
    let mut none = scene.clone();
    none.probes.clear();
    let (env_only, _) = render(&mut r, &frame(&none, true), "probes_env_only");
    let settings = lamplight::reference::ReferenceSettings {
        spp: 16,
        effects: lamplight::reference::Effects::parse("reflections").unwrap(),
        ..Default::default()
    };
    let truth = lamplight::reference::render_reference(&f, &settings, false).unwrap();
    save_image("probes_reference", &truth.to_display(EXPOSURE));
    let flip = |img: &HdrImage| {
        lamplight::metrics::flip(img, &truth, EXPOSURE)
            .unwrap()
            .mean
    };
    let (p, i, e) = (flip(&parallax), flip(&infinite), flip(&env_only));
    eprintln!("FLIP mean vs reference: parallax {p:.4}, infinite {i:.4}, environment only {e:.4}");
    assert!(
        p < i - 0.02,
        "parallax correction does not lower the error: {p} vs {i}"
    );
    assert!(i < e, "the probe is no better than the sky: {i} vs {e}");
    const BOUND: f64 = 0.2;
    assert!(p < BOUND, "parallax-corrected probe: FLIP {p}");
    assert!(
        e > BOUND,
        "the bound does not fail on the leaking environment frame: {e}"
    );
}

fn capture_pass(stats: &FrameStats) -> &lamplight::render::PassStats {
    stats
        .passes
        .iter()
        .find(|p| p.name == "probe_capture")
        .expect("the pass list names probe_capture")
}

/// The predicate of "this frame has no probe code": checked on a frame without probes
/// and shown to fail on one with them.
fn has_no_probe_code(stats: &FrameStats) -> Result<(), String> {
    let pass = capture_pass(stats);
    if pass.ran || stats.probes.enabled {
        return Err("the probe capture ran or PROBES is on".into());
    }
    let why = pass.reason.as_deref().unwrap_or("");
    if !why.contains("no reflection probes") {
        return Err(format!("the reason does not say why: {why:?}"));
    }
    if !stats
        .shader_specialisations
        .iter()
        .any(|s| s.starts_with("no PROBES"))
    {
        return Err(format!("{:?}", stats.shader_specialisations));
    }
    Ok(())
}

#[test]
fn a_frame_without_probes_has_no_probe_pass_and_says_why() {
    let mut scene = room();
    scene.probes.clear();
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let (_, without) = render(&mut r, &frame(&scene, false), "probes_none");
    has_no_probe_code(&without).unwrap();
    let (_, with) = render(&mut r, &frame(&room(), false), "probes_uniform_ambient");
    assert!(has_no_probe_code(&with).is_err());
    assert!(capture_pass(&with).ran && capture_pass(&with).ms.is_some());
    assert!(
        with.shader_specialisations
            .iter()
            .any(|s| s.starts_with("PROBES")),
        "{:?}",
        with.shader_specialisations
    );
    let p = &with.probes.probes[0];
    assert_eq!(p.name, "room_probe");
    assert!(p.capture_ms.is_some_and(|ms| ms > 0.0), "{p:?}");
}

fn captured(stats: &FrameStats) -> (bool, String) {
    let p = &stats.probes.probes[0];
    (p.captured, p.reason.clone())
}

#[test]
fn capture_policy() {
    let scene = room();
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let base = frame(&scene, false);
    let mut go = |f: &FrameData| captured(&r.render(f).unwrap());
    assert_eq!(go(&base).0, true, "first frame captures");
    let (again, why) = go(&base);
    assert!(!again, "a static scene is captured again: {why}");
    assert!(
        why.contains("nothing inside its influence changed"),
        "{why}"
    );
    // A light inside the room moves: captured again.
    let mut moved = base.clone();
    let mut lights = (*moved.lights).clone();
    lights[0].position += Vec3::new(0.5, 0.0, 0.0);
    moved.lights = Arc::new(lights);
    moved.lights_generation = lamplight::frame::next_generation();
    let (again, why) = go(&moved);
    assert!(again, "moving a light inside did not re-capture: {why}");
    assert!(why.contains("changed"), "{why}");
    assert!(!go(&moved).0, "the moved light, still, re-captures");
    // On demand.
    let mut probes = (*moved.probes).clone();
    probes[0].request += 1;
    let asked = moved.clone().with_probes(probes.clone());
    let (again, why) = go(&asked);
    assert!(again && why.contains("requested"), "{why}");
    // Once: a moved light no longer re-captures; every 2 frames: every other frame.
    probes[0].update = ProbeUpdate::Once;
    let once = moved.clone().with_probes(probes.clone());
    assert!(!go(&once).0);
    assert!(!go(&base.clone().with_probes(probes.clone())).0);
    probes[0].update = ProbeUpdate::Every(2);
    let every = base.clone().with_probes(probes);
    let runs: Vec<bool> = (0..4).map(|_| go(&every).0).collect();
    assert_eq!(runs.iter().filter(|c| **c).count(), 2, "{runs:?}");
}

#[test]
fn bad_extents_are_rejected_naming_the_probe() {
    // glTF: a warning naming the node, the probe left out.
    let path = asset("assets/scenes/reflection_room.gltf");
    let text = std::fs::read_to_string(&path).unwrap();
    let bad = text.replace("\"extent\": [\n      8.0,", "\"extent\": [\n      0.0,");
    assert_ne!(bad, text, "the test's edit did not apply");
    let scene = lamplight::scene::load_gltf_slice(bad.as_bytes(), None).unwrap();
    assert!(scene.probes.is_empty());
    let w = scene
        .warnings
        .iter()
        .find(|w| w.contains("room_probe"))
        .expect("a warning naming the probe");
    assert!(w.contains("extent"), "{w}");
    // Plain data (the ECS component's path): rejected by the renderer, in the stats.
    let mut p = ReflectionProbe::boxed("hall", Vec3::ZERO, Vec3::new(2.0, -1.0, 2.0));
    assert!(matches!(p.validate(), Err(ProbeError::BadExtent { .. })));
    let f = frame(&room(), false).with_probes(vec![p.clone()]);
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let stats = r.render(&f).unwrap();
    assert!(!stats.probes.enabled);
    assert!(
        stats.probes.rejected[0].contains("hall"),
        "{:?}",
        stats.probes
    );
    p = ReflectionProbe::boxed("hall", Vec3::ZERO, Vec3::splat(2.0));
    assert_eq!(p.validate(), Ok(()));
}

/// The ECS path: `spawn_scene` turns the file's probe into a `ReflectionProbe` entity,
/// the extracted frame carries it at the entity's translation, and moving the entity
/// moves the probe.
#[test]
fn ecs_component_reaches_the_frame() {
    use bevy_ecs::prelude::{Entity, With};
    use lamplight::ecs::prelude::*;
    let mut app = SceneApp::new(&room(), W, H);
    app.update();
    let f = app.frame().expect("a frame");
    assert_eq!(f.probes.len(), 1);
    assert_eq!(f.probes[0].name, "room_probe");
    assert_eq!(f.probes[0].position, Vec3::new(0.0, 2.0, 0.0));
    let e = app
        .world
        .query_filtered::<Entity, With<ReflectionProbe>>()
        .single(&app.world)
        .unwrap();
    app.world.get_mut::<Transform>(e).unwrap().translation = Vec3::new(1.0, 2.0, 0.0);
    app.update();
    assert_eq!(
        app.frame().unwrap().probes[0].position,
        Vec3::new(1.0, 2.0, 0.0)
    );
}
