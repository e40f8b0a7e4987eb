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
use lamplight::probes::{ProbeError, ProbeShape, ProbeUpdate, ReflectionProbe};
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

/// Two probes: the loop over the table (`PROBE_LOOP`) and the one-probe straight-line
/// code agree. A small probe first, where no visible surface lies, then the room's:
/// every pixel takes the room probe's light in both frames. Were the loop to stop at the
/// first probe, the two-probe frame would fall back to the sky (checked: it differs).
/// The room probe has full weight on every instance, so both frames compile the
/// environment fallback out (`PROBES_COVER`); a probe that covers half the room does not.
#[test]
fn a_second_probe_is_looped_over_and_full_cover_is_detected() {
    let scene = room();
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let one = frame(&scene, true);
    let (a, sa) = render(&mut r, &one, "probes_one");
    let room_probe = scene.probes[0].clone();
    // Up under the ceiling behind the camera, well away from every surface.
    let mut small = ReflectionProbe::boxed("small", room_probe.position, Vec3::splat(0.2));
    small.position.y += 1.5;
    small.position.z += 3.0;
    let two = one.clone().with_probes(vec![small, room_probe.clone()]);
    let (b, sb) = render(&mut r, &two, "probes_two");
    let specs = |s: &FrameStats| s.shader_specialisations.join(" | ");
    assert!(
        specs(&sa).contains("unrolled (no PROBE_LOOP)"),
        "{}",
        specs(&sa)
    );
    assert!(
        specs(&sb).contains("PROBE_LOOP: image-based light from 2"),
        "{}",
        specs(&sb)
    );
    for s in [&sa, &sb] {
        assert_eq!(s.probes.covered_by.as_deref(), Some("room_probe"));
        assert!(specs(s).contains("PROBES_COVER"), "{}", specs(s));
    }
    let largest = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .flat_map(|(x, y)| (0..3).map(move |c| (x[c] - y[c]).abs() / (1.0 + x[c].abs())))
        .fold(0.0f32, f32::max);
    assert!(
        largest < 2e-3,
        "one and two probes differ by {largest} (relative)"
    );
    // The sky instead of the room probe (the frame a loop stopping early would give).
    let mut sky_only = scene.clone();
    sky_only.probes.clear();
    let (c, _) = render(&mut r, &frame(&sky_only, true), "probes_sky_only");
    let sky_diff = mean_luminance(&c) - mean_luminance(&b);
    assert!(
        sky_diff.abs() > 0.05 * mean_luminance(&b),
        "sky and probe frames alike: {sky_diff}"
    );
    // A probe over half the room covers only part of what is visible.
    let mut half = room_probe;
    half.name = "half".into();
    let ProbeShape::Box { extent } = half.influence else {
        panic!("a box probe")
    };
    half.influence = ProbeShape::Box {
        extent: extent * Vec3::new(0.5, 1.0, 1.0),
    };
    let (_, sh) = render(&mut r, &one.clone().with_probes(vec![half]), "probes_half");
    assert_eq!(sh.probes.covered_by, None);
    assert!(!specs(&sh).contains("PROBES_COVER"), "{}", specs(&sh));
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

// ---- Probes baked with the lightmaps (`lamplight bake`, `bake::probes`) ----

use lamplight::bake::manifest::Manifest;
use lamplight::bake::{
    BakeError, BakeSettings, LightmapError, ProbeBakeSettings, ProbeFileError, bake_to_dir_with,
    load_frame_lightmaps,
};
use lamplight::ktx2::{CubeRgba, encode_rgba16f, parse_rgba};
use std::path::PathBuf;

/// A small bake of the closed room (coarse lightmaps, 4 rays per probe texel,
/// reflections only, no environment), made once per test run; tests that damage it
/// work on copies.
fn room_bake() -> &'static PathBuf {
    static DIR: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    DIR.get_or_init(|| {
        // In target/tmp, replaced by each run (not left behind in /tmp).
        let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("baked-probe");
        let _ = std::fs::remove_dir_all(&dir);
        let (settings, probes) = room_bake_settings();
        bake_to_dir_with(&room(), &settings, &probes, &dir, None, false).unwrap();
        dir
    })
}

/// Coarse lightmaps of every instance and light; 4 rays per probe texel, reflections.
fn room_bake_settings() -> (BakeSettings, ProbeBakeSettings) {
    let settings = BakeSettings {
        texels_per_unit: 1.0,
        samples: 4,
        bounces: 0,
        statics: lamplight::bake::Selection::All,
        lights: lamplight::bake::Selection::All,
        ..BakeSettings::default()
    };
    let probes = ProbeBakeSettings {
        samples: 4,
        effects: lamplight::reference::Effects::parse("reflections").unwrap(),
        environment: None,
    };
    (settings, probes)
}

fn copy_bake(name: &str) -> PathBuf {
    let to = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("baked-probe-{name}"));
    let _ = std::fs::remove_dir_all(&to);
    std::fs::create_dir_all(&to).unwrap();
    for e in std::fs::read_dir(room_bake()).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
    to
}

fn read_manifest(dir: &Path) -> Manifest {
    serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap()
}

fn write_manifest(dir: &Path, m: &Manifest) {
    std::fs::write(
        dir.join("manifest.json"),
        serde_json::to_vec_pretty(m).unwrap(),
    )
    .unwrap();
}

fn sha256(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The RGBA16F writer and reader round-trip every texel, alpha included, within f16
/// rounding; a damaged header and a truncated file are errors, not panics.
#[test]
fn ktx2_rgba16f_cube_round_trips_with_alpha() {
    let size = 8u32;
    let cube = CubeRgba {
        size,
        faces: std::array::from_fn(|f| {
            (0..size * size)
                .map(|i| {
                    let v = (f as f32 + 1.0) * (i as f32 * 0.37 + 0.01);
                    [v, v * 0.5, 1000.0 / (v + 1.0), (i % 3) as f32 / 2.0]
                })
                .collect()
        }),
    };
    let bytes = encode_rgba16f(&cube);
    let (back, levels, format) = parse_rgba(&bytes).unwrap();
    assert_eq!((back.size, levels), (size, 1));
    assert_eq!(format, lamplight::ktx2::CubeFormat::Rgba16f);
    for (a, b) in cube.faces.iter().zip(&back.faces) {
        for (x, y) in a.iter().zip(b) {
            for c in 0..4 {
                assert!(
                    (x[c] - y[c]).abs() <= x[c].abs() / 1024.0 + 1e-6,
                    "{x:?} {y:?}"
                );
            }
        }
    }
    // The RGB reader sees the same cube.
    let (rgb, _, _) = lamplight::ktx2::parse(&bytes).unwrap();
    assert_eq!(
        rgb.faces[3][5],
        [
            back.faces[3][5][0],
            back.faces[3][5][1],
            back.faces[3][5][2]
        ]
    );
    let mut bad = bytes.clone();
    bad[36] = 1; // faceCount
    assert!(matches!(
        parse_rgba(&bad),
        Err(lamplight::ktx2::Ktx2Error::NotCube(1))
    ));
    assert!(parse_rgba(&bytes[..bytes.len() - 9]).is_err());
}

/// `bake` writes the probe's cube beside the atlases and lists it with its hash and
/// settings; the manifest survives a JSON round trip, and loading hands the renderer
/// the cube (the capture's size, finite texels, the room's walls: no sky).
#[test]
fn bake_lists_the_probe_cube_in_the_manifest() {
    let dir = room_bake();
    let m = read_manifest(dir);
    assert_eq!(m.probes.len(), 1, "{:?}", m.probes);
    let p = &m.probes[0];
    assert_eq!(p.name, "room_probe");
    assert_eq!(p.position, [0.0, 2.0, 0.0]);
    assert_eq!(p.face_size, lamplight::probes::CAPTURE_SIZE);
    assert_eq!(sha256(&std::fs::read(dir.join(&p.file)).unwrap()), p.sha256);
    let ps = m.probe_settings.as_ref().expect("probe settings recorded");
    assert_eq!((ps.samples, ps.effects.as_str()), (4, "reflections"));
    let json = serde_json::to_string(&m).unwrap();
    assert_eq!(serde_json::from_str::<Manifest>(&json).unwrap(), m);
    let lm = load_frame_lightmaps(&room(), dir).unwrap();
    let cube = &lm.lightmaps.probes[0];
    assert_eq!(cube.name, "room_probe");
    let n = (cube.size * cube.size) as usize;
    assert_eq!(cube.texels.len(), 6 * 4 * n);
    let texels: Vec<f32> = cube
        .texels
        .iter()
        .map(|&h| lamplight::ktx2::f16_to_f32(h))
        .collect();
    assert!(texels.iter().all(|v| v.is_finite() && *v >= 0.0));
    // Closed room: every texel sees a wall (alpha 0), and the walls are lit.
    assert!(
        texels.chunks(4).all(|t| t[3] == 0.0),
        "the closed room's probe saw sky"
    );
    let mean = texels.chunks(4).map(|t| t[0] + t[1] + t[2]).sum::<f32>() / (6 * n) as f32;
    assert!(mean > 0.01, "the baked cube is black: mean {mean}");
    // Baking again is up to date (the probe file's hash is checked too).
    let (settings, probes) = room_bake_settings();
    let (r, _) = bake_to_dir_with(&room(), &settings, &probes, dir, None, false).unwrap();
    assert!(
        matches!(r, lamplight::bake::BakeReport::UpToDate { .. }),
        "{r:?}"
    );
}

/// A manifest written before probes were baked (no `probes`, no `probe_settings`, the
/// input hash without the probe part, as that baker computed it) still loads, with no
/// baked cube: the run time captures the probe.
#[test]
fn a_manifest_without_probes_still_loads() {
    let dir = copy_bake("old");
    let mut m = read_manifest(&dir);
    let settings = lamplight::bake::BakeSettings {
        statics: lamplight::bake::Selection::parse(&m.settings.statics).unwrap(),
        lights: lamplight::bake::Selection::parse(&m.settings.lights).unwrap(),
        texels_per_unit: m.settings.texels_per_unit,
        samples: m.settings.samples,
        bounces: m.settings.bounces,
        seed: m.settings.seed,
        padding: m.settings.padding,
        max_atlas_size: m.settings.max_atlas_size,
        denoise: m.settings.denoise,
    };
    m.input_hash = lamplight::bake::input_hash_with(&room(), &settings, None).unwrap();
    std::fs::remove_file(dir.join(&m.probes[0].file)).unwrap();
    m.probes.clear();
    m.probe_settings = None;
    write_manifest(&dir, &m);
    let text = std::fs::read_to_string(dir.join("manifest.json")).unwrap();
    assert!(!text.contains("\"probes\"") && !text.contains("probe_settings"));
    let lm = load_frame_lightmaps(&room(), &dir).expect("an old manifest loads");
    assert!(lm.lightmaps.probes.is_empty());
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let f = lm.probes_only().apply(frame(&room(), false));
    let (_, stats) = render(&mut r, &f, "baked_probe_old_manifest");
    let p = &stats.probes.probes[0];
    assert!(p.captured && !p.baked, "{p:?}");
    // The same hash edit on the new manifest (probes still listed) is a mismatch: the
    // probe part of the hash is checked.
    let mut m2 = read_manifest(room_bake());
    m2.input_hash = m.input_hash.clone();
    let dir2 = copy_bake("old2");
    write_manifest(&dir2, &m2);
    assert!(matches!(
        load_frame_lightmaps(&room(), &dir2),
        Err(LightmapError::SceneMismatch { .. })
    ));
}

fn probe_error(dir: &Path) -> ProbeFileError {
    match load_frame_lightmaps(&room(), dir) {
        Err(LightmapError::Load(BakeError::Probe(e))) => e,
        other => panic!("expected a baked-probe error, got {:?}", other.map(|_| ())),
    }
}

/// A missing, damaged, replaced or wrong-size probe cube is a typed error naming the
/// probe, never a panic or a silently black probe.
#[test]
fn a_damaged_probe_cube_is_a_typed_error() {
    let m = read_manifest(room_bake());
    let file = m.probes[0].file.clone();
    // Missing.
    let dir = copy_bake("missing");
    std::fs::remove_file(dir.join(&file)).unwrap();
    let e = probe_error(&dir);
    assert!(matches!(e, ProbeFileError::Missing { .. }), "{e}");
    assert!(e.to_string().contains("room_probe"), "{e}");
    // One byte changed: the hash says so.
    let dir = copy_bake("flipped");
    let mut bytes = std::fs::read(dir.join(&file)).unwrap();
    let k = bytes.len() / 2;
    bytes[k] ^= 0x40;
    std::fs::write(dir.join(&file), &bytes).unwrap();
    assert!(matches!(
        probe_error(&dir),
        ProbeFileError::HashMismatch { .. }
    ));
    // Garbage listed with its own hash: not a KTX2 cube.
    let dir = copy_bake("garbage");
    let garbage = b"this is not a cube map at all".to_vec();
    std::fs::write(dir.join(&file), &garbage).unwrap();
    let mut m2 = m.clone();
    m2.probes[0].sha256 = sha256(&garbage);
    write_manifest(&dir, &m2);
    assert!(matches!(probe_error(&dir), ProbeFileError::Corrupt { .. }));
    // A valid cube of the wrong face size, listed with its hash.
    let dir = copy_bake("size");
    let small = encode_rgba16f(&CubeRgba {
        size: 64,
        faces: std::array::from_fn(|_| vec![[0.5, 0.5, 0.5, 0.0]; 64 * 64]),
    });
    std::fs::write(dir.join(&file), &small).unwrap();
    let mut m3 = m.clone();
    m3.probes[0].sha256 = sha256(&small);
    write_manifest(&dir, &m3);
    let e = probe_error(&dir);
    assert!(
        matches!(e, ProbeFileError::FaceSize { found: 64, .. }),
        "{e}"
    );
}

/// Mean luminance over the pixels whose camera ray first hits a metal (metallic >= 0.5).
fn metal_mean(f: &FrameData, img: &HdrImage) -> f32 {
    let trace = lamplight::trace::TraceScene::build(f);
    let (mut sum, mut n) = (0.0f32, 0u32);
    for y in 0..f.view.height {
        for x in 0..f.view.width {
            let (o, d) = pixel_ray(f, x, y);
            let ray = lamplight::trace::Ray::new(o, d);
            let Some(hit) = trace.intersect(&ray) else {
                continue;
            };
            let sh = trace.surface(&ray, &hit);
            let m = &f.assets.materials[sh.material as usize];
            if m.metallic >= 0.5 {
                let c = img.pixels[(y * f.view.width + x) as usize];
                sum += 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
                n += 1;
            }
        }
    }
    assert!(n > 200, "only {n} metal pixels in view");
    sum / n as f32
}

/// Whether the metals show a probe's light: brighter than with probes off by a margin.
fn metals_show_probe(with: f32, off: f32) -> Result<(), String> {
    if with > off * 1.5 + 0.01 {
        Ok(())
    } else {
        Err(format!("metals {with:.4} vs {off:.4} without probes"))
    }
}

/// `render --lightmaps` with a baked probe: the stats say it was baked (not captured)
/// and why, and the metals reflect the baked cube. No environment, so without probes
/// the metals' specular sees nothing; the check fails on a frame whose baked cube was
/// replaced by a black one (the renderer does use the cube it is given, not a capture).
#[test]
fn a_frame_is_shaded_with_the_baked_cube() {
    let lm = load_frame_lightmaps(&room(), room_bake())
        .unwrap()
        .probes_only();
    let base = frame(&room(), false);
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let f = lm.apply(base.clone());
    let (baked, stats) = render(&mut r, &f, "baked_probe_frame");
    let p = &stats.probes.probes[0];
    assert!(p.baked && !p.captured, "{p:?}");
    assert!(
        p.reason.contains("baked") && p.reason.contains(".ktx2"),
        "{}",
        p.reason
    );
    // The next frame reuses the prefiltered cube.
    let again = r.render(&f).unwrap();
    assert!(
        again.probes.probes[0]
            .reason
            .contains("prefiltered at frame"),
        "{:?}",
        again.probes
    );
    let mut none = room();
    none.probes.clear();
    let off_frame = frame(&none, false);
    let (off, _) = render(&mut r, &off_frame, "baked_probe_off");
    let (with, without) = (metal_mean(&f, &baked), metal_mean(&off_frame, &off));
    eprintln!("metals: baked probe {with:.4}, probes off {without:.4}");
    metals_show_probe(with, without).unwrap();
    // A black baked cube: the same check fails.
    let mut black = (*lm.lightmaps).clone();
    black.probes[0].texels = Arc::new(vec![0u16; black.probes[0].texels.len()]);
    black.generation = lamplight::frame::next_generation();
    let mut lm_black = lm.clone();
    lm_black.lightmaps = Arc::new(black);
    let fb = lm_black.apply(base.clone());
    let (dark, sb) = render(&mut r, &fb, "baked_probe_black");
    assert!(sb.probes.probes[0].baked);
    let dark_mean = metal_mean(&fb, &dark);
    eprintln!("metals: black baked cube {dark_mean:.4}");
    assert!(
        metals_show_probe(dark_mean, without).is_err(),
        "the check passes a black cube: {dark_mean} vs {without}"
    );
    // And the capture of the same probe (no bake) lights the metals too, but is not
    // the baked frame.
    let (captured, sc) = render(&mut r, &base, "baked_probe_captured");
    assert!(sc.probes.probes[0].captured && !sc.probes.probes[0].baked);
    assert!(baked.pixels != captured.pixels);
}

/// The ECS path (what `render --lightmaps` runs): `SceneApp::set_lightmaps` makes the
/// bake the `LoadedLightmaps`, whose baked cube reaches the renderer; removing the
/// lightmaps again makes the probe capture.
#[test]
fn ecs_lightmaps_carry_the_baked_cube() {
    use lamplight::ecs::prelude::*;
    let lm = load_frame_lightmaps(&room(), room_bake())
        .unwrap()
        .probes_only();
    let ctx = gpu();
    let mut app = SceneApp::new(&room(), W, H);
    app.set_output(RenderOutput::Headless(Box::new(HeadlessRenderer::new(
        &ctx,
    ))));
    app.set_lightmaps(Some(&lm));
    app.update();
    let stats = app.last_frame().stats.clone().expect("a frame");
    let p = &stats.probes.probes[0];
    assert!(p.baked && !p.captured, "{p:?}");
    app.set_lightmaps(None);
    app.update();
    let stats = app.last_frame().stats.clone().expect("a frame");
    let p = &stats.probes.probes[0];
    assert!(p.captured && !p.baked, "{p:?}");
}
