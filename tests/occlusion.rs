//! Occlusion culling (issue 24.4): frames drawn with culling are bit-identical to
//! frames drawing everything, on several views of the walled arena
//! (`assets/scenes/arena_occluded_256.gltf`), including the one where the walls hide
//! most instances, which culls some; a camera walking through the gap keeps culling
//! frame after frame, and walls sliding away show what they hid that very frame
//! (the second phase draws it). A view where nothing is hidden is tested only every
//! few frames, and culling resumes after a cut to a view that hides a lot.

mod common;

use common::gpu;
use glam::{Mat4, Vec3};
use lamplight::frame::{Exposure, FrameData, GeometrySettings, ViewData, ViewSettings};
use lamplight::render::HeadlessRenderer;
use lamplight::render::geometry::{QUIET_FRAMES, QUIET_PERIOD};
use lamplight::scene::{Scene, load_gltf};
use std::path::Path;
use std::sync::Arc;

const W: u32 = 480;
const H: u32 = 270;

fn scene() -> Scene {
    load_gltf(Path::new("assets/scenes/arena_occluded_256.gltf")).unwrap()
}

/// Levels of detail stay on in the first test (both renderers see the same frames, so
/// choose the same levels); the second test's renderers see different histories, so
/// turns them off: hysteresis would differ, not culling.
fn settings(occlusion: bool) -> ViewSettings {
    with_lod(occlusion, true)
}

/// Lit by deferred-naive: every pixel sums its lights in one fixed order (the light-list
/// methods build their lists with atomics, whose order can move a pixel by 1/255 between
/// renderers even when the G-buffers are identical).
fn with_lod(occlusion: bool, lod: bool) -> ViewSettings {
    ViewSettings {
        exposure: Exposure::Manual(1.0),
        lighting: lamplight::frame::LightingMethod::DeferredNaive,
        geometry: GeometrySettings {
            occlusion,
            lod,
            ..GeometrySettings::REDUCED
        },
        ..Default::default()
    }
}

/// The frame from camera `camera` of the scene, or looking from `eye` at `target`.
fn frame(scene: &Scene, view: View, occlusion: bool) -> FrameData {
    let mut s = scene.clone();
    match view {
        View::Camera(name) => {
            let i = s.cameras.iter().position(|c| c.name == name).unwrap();
            s.cameras.swap(0, i);
        }
        View::Look(eye, target) => {
            s.cameras
                .insert(0, common::camera_looking_at(eye, target, 60.0));
        }
    }
    FrameData::from_scene(&s, W, H, settings(occlusion))
}

#[derive(Clone, Copy)]
enum View {
    Camera(&'static str),
    Look(Vec3, Vec3),
}

/// Panics, with how many pixels differ and by how much, unless `a` and `b` are equal.
fn assert_same(a: &image::RgbaImage, b: &image::RgbaImage, what: &str) {
    let diff: Vec<u8> = a
        .as_raw()
        .iter()
        .zip(b.as_raw())
        .map(|(x, y)| x.abs_diff(*y))
        .collect();
    let n = diff.chunks(4).filter(|p| p.iter().any(|&d| d > 0)).count();
    let max = diff.iter().copied().max().unwrap_or(0);
    assert!(n == 0, "{what}: {n} pixels differ, by up to {max}/255");
}

/// Renders `frames` frames of `frame`; the last image and its culled count.
fn render(r: &mut HeadlessRenderer, frame: &FrameData, frames: u32) -> (image::RgbaImage, u32) {
    let mut culled = 0;
    for _ in 0..frames {
        culled = r.render(frame).unwrap().geometry.occlusion_culled;
    }
    (r.read_image().unwrap(), culled)
}

#[test]
fn culled_frames_are_bit_identical_to_drawing_everything() {
    let ctx = gpu();
    let scene = scene();
    let views = [
        ("occluded", View::Camera("occluded")),
        ("overview", View::Camera("camera")),
        (
            "side",
            View::Look(Vec3::new(-36.0, 2.0, 10.0), Vec3::new(0.0, 1.0, 0.0)),
        ),
        (
            "low",
            View::Look(Vec3::new(0.0, 0.8, 31.0), Vec3::new(0.0, 0.8, 0.0)),
        ),
    ];
    let mut culled_total = 0;
    for (name, view) in views {
        let mut on = HeadlessRenderer::new(&ctx);
        let mut off = HeadlessRenderer::new(&ctx);
        let f_on = frame(&scene, view, true);
        let (reference, none) = render(&mut off, &frame(&scene, view, false), 1);
        assert_eq!(none, 0);
        let first = on.render(&f_on).unwrap().geometry;
        assert_eq!(
            first.occlusion_culled, 0,
            "nothing to test against on frame 1"
        );
        assert!(first.occlusion_reason.is_some());
        let (image, culled) = render(&mut on, &f_on, 2);
        common::save_image(&format!("occlusion_{name}"), &image);
        assert_same(
            &image,
            &reference,
            &format!("view {name}, {culled} instances culled"),
        );
        if name == "occluded" {
            assert!(
                culled >= 50,
                "the walls hide most instances: {culled} culled"
            );
            // The image is not empty: the gap shows the arena.
            let lit = image.pixels().filter(|p| p.0[..3].iter().any(|&c| c > 40));
            assert!(lit.count() > (W * H / 20) as usize);
        }
        culled_total += culled;
    }
    assert!(culled_total > 0);
}

/// The camera `step` frames along a walk from behind the walls into the gap.
fn walked(base: &FrameData, step: u32) -> FrameData {
    let mut f = base.clone();
    let t = step as f32;
    let world = Mat4::from_translation(Vec3::new(0.15 * t, 0.0, -0.6 * t))
        * Mat4::from_rotation_y(0.01 * t)
        * base.view.world_from_view;
    f.view = ViewData {
        world_from_view: world,
        view_from_world: world.inverse(),
        ..base.view
    };
    f
}

#[test]
fn a_moving_camera_keeps_culling_and_moved_walls_show_what_they_hid() {
    let ctx = gpu();
    let scene = scene();
    let mut base = frame(&scene, View::Camera("occluded"), true);
    base.view.settings = with_lod(true, false);
    let mut off_base = base.clone();
    off_base.view.settings = with_lod(false, false);
    let mut r = HeadlessRenderer::new(&ctx);
    let mut off = HeadlessRenderer::new(&ctx);
    // Every frame of the walk moves the camera: each must equal drawing everything,
    // and the walls still hide most of the arena, so each culls.
    let mut culled_while_moving = Vec::new();
    for step in 0..6 {
        let stats = r.render(&walked(&base, step)).unwrap().geometry;
        let image = r.read_image().unwrap();
        off.render(&walked(&off_base, step)).unwrap();
        let reference = off.read_image().unwrap();
        assert_same(&image, &reference, &format!("walk step {step}: {stats:?}"));
        assert_eq!(
            stats.occlusion_tested,
            stats.occlusion_early + stats.occlusion_late + stats.occlusion_culled,
            "{stats:?}"
        );
        if step > 0 {
            culled_while_moving.push(stats.occlusion_culled);
        }
    }
    assert!(
        culled_while_moving.iter().all(|&c| c >= 20),
        "culling continues while the camera moves: {culled_while_moving:?}"
    );

    // Back behind the walls for two frames; then the walls drop away: what they hid
    // is drawn that very frame by the second phase, and the image is exact.
    let (_, culled) = render(&mut r, &base, 2);
    assert!(culled > 0);
    let mut opened = base.clone();
    let mut instances = (*base.instances).clone();
    for inst in instances.iter_mut().rev().take(2) {
        inst.world = Mat4::from_translation(Vec3::new(0.0, -20.0, 0.0)) * inst.world;
        inst.bounds = inst
            .bounds
            .transformed(&Mat4::from_translation(Vec3::new(0.0, -20.0, 0.0)));
    }
    opened.instances = Arc::new(instances);
    opened.instances_generation += 1;
    let stats = r.render(&opened).unwrap().geometry;
    assert!(
        stats.occlusion_late >= 50,
        "the second phase draws what the walls hid: {stats:?}"
    );
    let image = r.read_image().unwrap();
    let mut opened_off = opened.clone();
    opened_off.view.settings = with_lod(false, false);
    let (reference, _) = render(&mut off, &opened_off, 1);
    assert_same(&image, &reference, "the walls dropped away");
}

#[test]
fn a_view_hiding_nothing_is_tested_rarely_and_culling_resumes_after_a_cut() {
    let ctx = gpu();
    let scene = scene();
    // Straight down from high above: every instance stands on the floor in plain view.
    let top = View::Look(Vec3::new(0.0, 60.0, 0.01), Vec3::ZERO);
    let mut r = HeadlessRenderer::new(&ctx);
    let mut off = HeadlessRenderer::new(&ctx);
    let mut tested = 0;
    let frames = 12u64;
    for n in 0..frames {
        let stats = r.render(&frame(&scene, top, true)).unwrap().geometry;
        if stats.occlusion_tested > 0 {
            tested += 1;
            assert_eq!(
                stats.occlusion_hidden, 0,
                "nothing is hidden from above: {stats:?}"
            );
        } else if n >= QUIET_FRAMES as u64 {
            assert!(
                stats
                    .occlusion_reason
                    .as_deref()
                    .is_some_and(|r| r.contains("found nothing hidden")),
                "{stats:?}"
            );
        }
    }
    assert!(
        tested <= QUIET_FRAMES as u64 + frames / QUIET_PERIOD,
        "{tested} of {frames} frames tested"
    );
    let (reference, _) = render(&mut off, &frame(&scene, top, false), 1);
    assert_same(&r.read_image().unwrap(), &reference, "the view from above");
    // A cut to the walled view: within one period a frame tests and culls again, and
    // every frame equals drawing everything.
    let walled = frame(&scene, View::Camera("occluded"), true);
    let (walled_reference, _) =
        render(&mut off, &frame(&scene, View::Camera("occluded"), false), 1);
    let mut culled = Vec::new();
    for _ in 0..QUIET_PERIOD + 1 {
        culled.push(r.render(&walled).unwrap().geometry.occlusion_culled);
        assert_same(&r.read_image().unwrap(), &walled_reference, "after the cut");
    }
    assert!(
        culled.last().is_some_and(|&c| c >= 50),
        "culling resumed: {culled:?}"
    );
}
