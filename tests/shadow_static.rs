//! Static and dynamic shadow casters cached apart (issue 24): a map whose only moved
//! casters are dynamic restores its static casters' depth from the static-depth atlas
//! and draws only the dynamic ones, giving the image a fresh renderer draws, bit for
//! bit; a moved static caster redraws the static depth; and a restore that loses or
//! skips the static depth is caught (real frames on the device, real glTF files).

mod common;

use common::{camera_looking_at, gpu, plane, unit_box};
use glam::{Mat4, Vec3};
use lamplight::frame::{FrameData, ShadowConfig, ShadowSettings, ViewSettings};
use lamplight::render::{FrameStats, HeadlessRenderer, ShadowMapState};
use lamplight::scene::{LightKind, Material, Scene, SceneInstance, SceneLight};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

const W: u32 = 160;
const H: u32 = 120;
/// Instance indices: the floor and the box are static, the small box dynamic.
const STATIC_BOX: usize = 1;
const DYNAMIC_BOX: usize = 2;

fn material() -> Material {
    Material {
        name: "m".into(),
        base_color: [0.8, 0.8, 0.8, 1.0],
        roughness: 0.8,
        ..Default::default()
    }
}

/// A floor and a box (static casters) and a small box (dynamic) under a point light of
/// range 5 at (0, 1.5, 0): the map looking down holds all three.
fn scene() -> Scene {
    let mut scene = Scene::default();
    let floor = scene.assets.add_mesh(plane(20.0));
    let cube = scene.assets.add_mesh(unit_box());
    let mat = scene.assets.add_material(material());
    for (name, mesh, world) in [
        ("floor", floor, Mat4::IDENTITY),
        (
            "box",
            cube,
            Mat4::from_scale_rotation_translation(
                Vec3::splat(0.5),
                glam::Quat::IDENTITY,
                Vec3::new(0.5, 0.25, 0.3),
            ),
        ),
        (
            "ball",
            cube,
            Mat4::from_scale_rotation_translation(
                Vec3::splat(0.3),
                glam::Quat::IDENTITY,
                Vec3::new(-0.5, 0.5, -0.3),
            ),
        ),
    ] {
        scene.instances.push(SceneInstance {
            name: name.into(),
            mesh,
            material: mat,
            world,
        });
    }
    scene.static_instances = vec![0, STATIC_BOX];
    scene.lights.push(SceneLight {
        name: "lamp".into(),
        kind: LightKind::Point {
            color: Vec3::ONE,
            intensity: 40.0,
            range: 5.0,
            radius: 0.0,
        },
        world: Mat4::from_translation(Vec3::new(0.0, 1.5, 0.0)),
    });
    let eye = Vec3::new(0.0, 1.5, 0.0) + Vec3::new(0.3, 0.9, 1.0).normalize() * 5.0;
    scene
        .cameras
        .push(camera_looking_at(eye, Vec3::new(0.0, 0.3, 0.0), 60.0));
    scene
}

fn frame(settings: ViewSettings) -> FrameData {
    let mut f = FrameData::from_scene(&scene(), W, H, settings);
    Arc::make_mut(&mut f.lights)[0].shadows = ShadowSettings::on(1024);
    f
}

/// Moves instance `i` by `by`.
fn shift(f: &mut FrameData, i: usize, by: Vec3) {
    let inst = &mut Arc::make_mut(&mut f.instances)[i];
    let m = Mat4::from_translation(by);
    inst.world = m * inst.world;
    inst.bounds = inst.bounds.transformed(&m);
    f.instances_generation += 1;
}

fn render(r: &mut HeadlessRenderer, f: &FrameData) -> (FrameStats, Vec<f32>) {
    let s = r.render(f).unwrap();
    let img = r.read_hdr().unwrap();
    (s, img.pixels.iter().flatten().copied().collect())
}

fn renderer(ctx: &lamplight::render::GpuContext) -> HeadlessRenderer {
    let mut r = HeadlessRenderer::new(ctx);
    r.keep_hdr(true);
    r
}

fn reasons(s: &FrameStats, state: ShadowMapState) -> Vec<String> {
    s.shadow_maps
        .iter()
        .filter(|m| m.state == state)
        .map(|m| m.reason.clone().unwrap_or_default())
        .collect()
}

#[test]
fn a_moving_dynamic_caster_over_restored_static_depth_matches_a_fresh_renderer() {
    let ctx = gpu();
    let mut r = renderer(&ctx);
    let mut f = frame(ViewSettings::default());
    // First frame: the maps holding static and dynamic casters draw their static depth.
    let (s0, img0) = render(&mut r, &f);
    assert!(s0.shadow_atlas.static_drawn > 0, "{:?}", s0.shadow_atlas);
    assert!(
        reasons(&s0, ShadowMapState::Rendered)
            .iter()
            .any(|r| r.contains("the static-depth atlas held none of it")),
        "{:?}",
        s0.shadow_maps
    );

    // The dynamic box moves: its maps restore the static depth and draw it alone.
    shift(&mut f, DYNAMIC_BOX, Vec3::new(0.1, 0.0, 0.7));
    let (s1, img1) = render(&mut r, &f);
    assert!(s1.shadow_atlas.restored > 0, "{:?}", s1.shadow_maps);
    assert_eq!(s1.shadow_atlas.static_drawn, 0, "{:?}", s1.shadow_maps);
    let restored = reasons(&s1, ShadowMapState::Restored);
    assert!(
        restored.iter().all(|r| r
            .starts_with("only dynamic casters in its frustum moved: the depth of its")
            && r.contains("copied from the static-depth atlas")),
        "{restored:?}"
    );
    // Maps that see only static casters are kept.
    assert!(s1.shadow_atlas.reused > 0, "{:?}", s1.shadow_maps);
    assert_ne!(img1, img0, "the dynamic box's shadow moved");

    let (sf, expected) = render(&mut renderer(&ctx), &f);
    assert_eq!(sf.shadow_atlas.restored, 0);
    assert_eq!(
        img1, expected,
        "restored + dynamic == a fresh renderer's image"
    );

    // The same history with the static cache off draws those maps whole: same image.
    let whole = ViewSettings {
        shadows: ShadowConfig {
            static_cache: false,
            ..ShadowConfig::DEFAULT
        },
        ..ViewSettings::default()
    };
    let mut off = renderer(&ctx);
    let mut g = frame(whole);
    render(&mut off, &g);
    shift(&mut g, DYNAMIC_BOX, Vec3::new(0.1, 0.0, 0.7));
    let (so, img_off) = render(&mut off, &g);
    assert_eq!(
        (so.shadow_atlas.restored, so.shadow_atlas.static_drawn),
        (0, 0)
    );
    assert!(so.shadow_atlas.rendered >= s1.shadow_atlas.restored);
    assert_eq!(img_off, expected);

    // The static box moves: its maps draw their static depth again.
    shift(&mut f, STATIC_BOX, Vec3::new(-0.2, 0.0, 0.2));
    let (s2, img2) = render(&mut r, &f);
    assert!(s2.shadow_atlas.static_drawn > 0, "{:?}", s2.shadow_maps);
    assert!(
        reasons(&s2, ShadowMapState::Rendered)
            .iter()
            .any(|r| r.contains("a static caster in its frustum")),
        "{:?}",
        s2.shadow_maps
    );
    let (_, expected2) = render(&mut renderer(&ctx), &f);
    assert_eq!(img2, expected2, "a moved static caster is drawn anew");
    assert_ne!(img2, img1);
}

fn scratch() -> PathBuf {
    std::env::temp_dir().join(format!("lamplight-static-{}", std::process::id()))
}

fn asset(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets").join(p)
}

/// `render` of arena_static_64 with 16 spheres moving (4 frames), optionally through a
/// shader override directory; returns its RGBA8 image and stats.
fn render_arena(
    tag: &str,
    args: &[&str],
    shader_dir: Option<&Path>,
) -> (Vec<u8>, serde_json::Value) {
    let dir = scratch();
    std::fs::create_dir_all(&dir).unwrap();
    let (out, stats) = (
        dir.join(format!("{tag}.png")),
        dir.join(format!("{tag}.json")),
    );
    let mut c = Command::new(env!("CARGO_BIN_EXE_lamplight"));
    c.env_remove("DISPLAY").env_remove("WAYLAND_DISPLAY");
    if let Some(d) = shader_dir {
        c.env("LAMPLIGHT_SHADER_DIR", d);
    }
    let o = c
        .arg("render")
        .arg(asset("scenes/arena_static_64.gltf"))
        // A fixed exposure: auto exposure adapts with the wall clock.
        .args([
            "--size",
            "320x180",
            "--exposure",
            "-2.2",
            "--shadows",
            "1024",
        ])
        .args(["--animate-dynamic", "--warmup", "2", "--frames", "2"])
        .args(args)
        .arg("--out")
        .arg(&out)
        .arg("--stats")
        .arg(&stats)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let img = image::open(&out).unwrap().to_rgba8().into_raw();
    let s = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
    (img, s)
}

/// A shader override directory whose restore pass's fragment shader body is `body`.
fn broken_restore(tag: &str, body: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lamplight-static-{}-{tag}", std::process::id()));
    let file = dir.join("shadows/restore.wgsl");
    std::fs::create_dir_all(file.parent().unwrap()).unwrap();
    let src = include_str!("../shaders/shadows/restore.wgsl");
    let good = "    return textureLoad(static_depth, vec2<i32>(p.xy), 0);";
    assert!(src.contains(good));
    std::fs::write(&file, src.replace(good, body)).unwrap();
    dir
}

#[test]
fn the_arena_with_moving_spheres_is_the_same_split_or_whole_and_a_lost_restore_shows() {
    let (split, s_split) = render_arena("split", &[], None);
    let atlas = &s_split["shadow_atlas_last_frame"];
    assert!(atlas["restored"].as_u64().unwrap() > 0, "{atlas}");
    let (whole, s_whole) = render_arena("whole", &["--no-static-shadow-cache"], None);
    let atlas_whole = &s_whole["shadow_atlas_last_frame"];
    assert_eq!(atlas_whole["restored"], 0, "{atlas_whole}");
    assert_eq!(
        split, whole,
        "static cache + dynamic redraw == full redraw, bit for bit"
    );

    // A restore that writes the far depth loses every static caster's shadow in the
    // restored maps: the image only gets brighter, and visibly so.
    let lost = broken_restore("lost", "    return 0.0;");
    let (img, _) = render_arena("lost", &[], Some(&lost));
    let (mut brighter, mut darker) = (0, 0);
    for (a, b) in img.chunks(4).zip(split.chunks(4)) {
        let (la, lb): (u32, u32) = (
            a[..3].iter().map(|&x| x as u32).sum(),
            b[..3].iter().map(|&x| x as u32).sum(),
        );
        brighter += (la > lb) as u32;
        darker += (la < lb) as u32;
    }
    eprintln!("lost restore: {brighter} pixels brighter, {darker} darker");
    assert!(
        brighter > 200,
        "the static shadows should vanish: {brighter} brighter pixels"
    );
    assert_eq!(darker, 0, "losing occluders never darkens");

    // A restore that leaves the block as it was (skipped) keeps the dynamic casters'
    // old shadows: the image differs too.
    let skipped = broken_restore("skipped", "    discard;\n    return 0.0;");
    let (img, _) = render_arena("skipped", &[], Some(&skipped));
    let changed = img.iter().zip(&split).filter(|(a, b)| a != b).count();
    eprintln!("skipped restore: {changed} channels differ");
    assert!(
        changed > 50,
        "a skipped restore should show: {changed} channels differ"
    );
    for d in [lost, skipped, scratch()] {
        let _ = std::fs::remove_dir_all(d);
    }
}
