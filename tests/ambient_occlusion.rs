//! Screen-space ambient occlusion on the real driver (lavapipe), against closed forms of
//! the definition on `frame::AmbientOcclusion` and the CPU reference's ray-traced AO.
//!
//! The inner-corner closed form: a point on a floor at distance `d` from the edge of an
//! infinite perpendicular wall. By Malley's method, cosine-weighted directions about the
//! floor normal project to points uniform on the unit disk of the floor plane; a
//! direction with horizontal component `ω_x` towards the wall hits it after `d / ω_x`,
//! within `R` when `ω_x ≥ a = d / R`. That disk segment has area `acos a − a √(1 − a²)`,
//! so `AO(d) = 1 − (acos a − a √(1 − a²)) / π` for `a < 1`, and 1 beyond (½ at the edge,
//! and everywhere as `R → ∞`).

mod common;

use common::*;
use glam::{Mat4, Vec3};
use lamplight::frame::{
    AmbientOcclusion, AoError, AoMode, AoQuality, DebugView, Exposure, FrameData, LightingMethod,
    ViewSettings,
};
use lamplight::render::HeadlessRenderer;
use lamplight::scene::{LightKind, Material, Scene, SceneLight};

const W: u32 = 320;
const H: u32 = 180;
const R: f32 = 0.5;

fn ssao(radius: f32) -> AmbientOcclusion {
    AmbientOcclusion::ssao(radius, AoQuality::High).expect("valid")
}

fn settings(view: DebugView, ao: AmbientOcclusion) -> ViewSettings {
    ViewSettings {
        debug_view: view,
        ambient_occlusion: ao,
        lighting: LightingMethod::DeferredNaive,
        ..common::settings()
    }
}

/// The `ao` view as visibility per pixel (the grey level / 255).
fn ao_image(r: &mut HeadlessRenderer, scene: &Scene, ao: AmbientOcclusion) -> Vec<f32> {
    let frame = FrameData::from_scene(scene, W, H, settings(DebugView::Ao, ao));
    r.render(&frame).expect("frame renders");
    let img = r.read_image().expect("readback");
    img.pixels().map(|p| p[0] as f32 / 255.0).collect()
}

/// The floor and a wall through x = 0 facing +x, both 100 m across.
fn corner(eye: Vec3, target: Vec3) -> Scene {
    let mut s = Scene::default();
    add(&mut s, plane(50.0), Material::default(), Mat4::IDENTITY);
    add(
        &mut s,
        plane(50.0),
        Material::default(),
        Mat4::from_rotation_z(-std::f32::consts::FRAC_PI_2),
    );
    s.cameras.push(camera_looking_at(eye, target, 60.0));
    s
}

/// The closed form above.
fn wedge_ao(d: f32, r: f32) -> f32 {
    let a = (d / r).clamp(0.0, 1.0);
    1.0 - (a.acos() - a * (1.0 - a * a).sqrt()) / std::f32::consts::PI
}

/// Floor pixels of the corner scene away from the image border, with their distance
/// from the edge.
fn floor_pixels(frame: &FrameData) -> Vec<(usize, f32)> {
    let mut v = Vec::new();
    for y in 8..H - 8 {
        for x in 8..W - 8 {
            let (o, d) = pixel_ray(frame, x, y);
            if d.y >= -1e-3 {
                continue;
            }
            let p = o + d * (-o.y / d.y);
            if p.x > 0.01 && p.x < 2.0 * R && p.z.abs() < 3.0 {
                v.push(((y * W + x) as usize, p.x));
            }
        }
    }
    v
}

/// Mean |AO − closed form| over the floor pixels, and the mean AO within R/4 of the edge.
fn corner_error(ao: &[f32], pixels: &[(usize, f32)]) -> (f32, f32) {
    let err = pixels
        .iter()
        .map(|&(i, d)| (ao[i] - wedge_ao(d, R)).abs())
        .sum::<f32>()
        / pixels.len() as f32;
    let near: Vec<f32> = pixels
        .iter()
        .filter(|(_, d)| *d < 0.25 * R)
        .map(|&(i, _)| ao[i])
        .collect();
    (err, near.iter().sum::<f32>() / near.len().max(1) as f32)
}

/// The corner test's thresholds: mean error ≤ 0.06 and visible darkening at the edge
/// (the closed form's mean there is about 0.6).
fn corner_passes(ao: &[f32], pixels: &[(usize, f32)]) -> bool {
    let (err, near) = corner_error(ao, pixels);
    err <= 0.06 && near < 0.8
}

#[test]
fn an_open_plane_is_unoccluded_from_every_angle_and_distance() {
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    // elevation angles down to grazing, distances from near to far
    for (elevation, distance) in [
        (60.0f32, 3.0f32),
        (30.0, 3.0),
        (10.0, 3.0),
        (3.0, 3.0),
        (30.0, 30.0),
        (10.0, 60.0),
    ] {
        let mut s = Scene::default();
        add(&mut s, plane(400.0), Material::default(), Mat4::IDENTITY);
        let e = elevation.to_radians();
        let eye = Vec3::new(0.0, distance * e.sin(), distance * e.cos());
        s.cameras.push(camera_looking_at(eye, Vec3::ZERO, 60.0));
        let ao = ao_image(&mut r, &s, ssao(R));
        let frame = FrameData::from_scene(&s, W, H, settings(DebugView::Ao, ssao(R)));
        // pixels that see the plane well inside its 400 m edge
        let seen: Vec<f32> = (0..W * H)
            .filter(|i| {
                let (o, d) = pixel_ray(&frame, i % W, i / W);
                d.y < -1e-3 && (o + d * (-o.y / d.y)).abs().max_element() < 300.0
            })
            .map(|i| ao[i as usize])
            .collect();
        assert!(
            seen.len() > (W * H / 4) as usize,
            "the plane fills the view"
        );
        let mean = seen.iter().sum::<f32>() / seen.len() as f32;
        let min = seen.iter().copied().fold(1.0, f32::min);
        assert!(
            mean >= 0.98 && min >= 0.85,
            "open plane at {elevation}° from {distance} m: mean AO {mean:.3}, min {min:.3}"
        );
    }
}

#[test]
fn an_inner_corner_matches_the_closed_form_and_the_check_fails_without_ao() {
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let s = corner(Vec3::new(2.2, 1.6, 2.2), Vec3::new(0.3, 0.2, 0.0));
    let frame = FrameData::from_scene(&s, W, H, settings(DebugView::Ao, ssao(R)));
    let pixels = floor_pixels(&frame);
    assert!(
        pixels.len() > 2000,
        "{} floor pixels near the edge",
        pixels.len()
    );
    let ao = ao_image(&mut r, &s, ssao(R));
    let img = image::RgbaImage::from_fn(W, H, |x, y| {
        let v = (ao[(y * W + x) as usize] * 255.0) as u8;
        image::Rgba([v, v, v, 255])
    });
    save_image("ao_corner", &img);
    let (err, near) = corner_error(&ao, &pixels);
    assert!(
        corner_passes(&ao, &pixels),
        "corner: mean |AO - closed form| {err:.4}, mean AO near the edge {near:.3}"
    );
    // The comparator must fail on a frame without the effect, and on a black one.
    assert!(!corner_passes(&vec![1.0; ao.len()], &pixels));
    assert!(!corner_passes(&vec![0.0; ao.len()], &pixels));
    // AO off: the view is white, which the check rejects.
    let off = ao_image(&mut r, &s, AmbientOcclusion::DEFAULT);
    assert!(off.iter().all(|v| *v == 1.0 || *v == 0.0));
    assert!(!corner_passes(&off, &pixels));
}

#[test]
fn no_dark_halo_on_a_far_wall_behind_a_near_box() {
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    // a wall 6 m behind a box, gap far above R
    let mut s = Scene::default();
    add(
        &mut s,
        plane(50.0),
        Material::default(),
        Mat4::from_translation(Vec3::new(0.0, 0.0, -8.0))
            * Mat4::from_rotation_x(std::f32::consts::FRAC_PI_2),
    );
    add(
        &mut s,
        unit_box(),
        Material::default(),
        Mat4::from_translation(Vec3::new(0.0, 0.0, -2.0)),
    );
    s.cameras.push(camera_looking_at(
        Vec3::ZERO,
        Vec3::new(0.0, 0.0, -1.0),
        60.0,
    ));
    let ao = ao_image(&mut r, &s, ssao(R));
    // which pixels are the box: by the depth view
    let frame = FrameData::from_scene(&s, W, H, settings(DebugView::Depth, ssao(R)));
    r.render(&frame).unwrap();
    let depth = r.read_image().unwrap();
    let wall_level = depth.get_pixel(4, 4)[0];
    let is_box = |x: u32, y: u32| depth.get_pixel(x, y)[0].abs_diff(wall_level) > 8;
    let mut next_to_box = Vec::new();
    for y in 4..H - 4 {
        for x in 4..W - 4 {
            if !is_box(x, y)
                && (-3i32..=3).any(|dy| {
                    (-3i32..=3).any(|dx| is_box((x as i32 + dx) as u32, (y as i32 + dy) as u32))
                })
            {
                next_to_box.push(ao[(y * W + x) as usize]);
            }
        }
    }
    assert!(
        next_to_box.len() > 100,
        "{} silhouette pixels",
        next_to_box.len()
    );
    let min = next_to_box.iter().copied().fold(1.0, f32::min);
    let mean = next_to_box.iter().sum::<f32>() / next_to_box.len() as f32;
    assert!(
        min >= 0.9 && mean >= 0.97,
        "far wall beside the box silhouette: min AO {min:.3}, mean {mean:.3}"
    );
}

/// Linear HDR radiance of the corner lit by `light` and `ambient`, AO on or off.
fn corner_hdr(r: &mut HeadlessRenderer, light: bool, ambient: f32, ao: bool) -> Vec<[f32; 3]> {
    let mut s = corner(Vec3::new(2.2, 1.6, 2.2), Vec3::new(0.3, 0.2, 0.0));
    if light {
        s.lights.push(SceneLight {
            name: "bulb".into(),
            kind: LightKind::Point {
                color: Vec3::ONE,
                intensity: 4.0,
                range: 100.0,
                radius: 0.0,
            },
            world: Mat4::from_translation(Vec3::new(1.0, 1.5, 1.0)),
        });
    }
    let view = ViewSettings {
        ambient: Vec3::splat(ambient),
        exposure: Exposure::Manual(1.0),
        ..settings(
            DebugView::Final,
            if ao {
                ssao(R)
            } else {
                AmbientOcclusion::DEFAULT
            },
        )
    };
    let frame = FrameData::from_scene(&s, W, H, view);
    r.keep_hdr(true);
    r.render(&frame).expect("frame renders");
    r.read_hdr().expect("hdr readback").pixels
}

#[test]
fn ao_attenuates_ambient_light_and_not_direct_light() {
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let frame = FrameData::from_scene(
        &corner(Vec3::new(2.2, 1.6, 2.2), Vec3::new(0.3, 0.2, 0.0)),
        W,
        H,
        settings(DebugView::Final, ssao(R)),
    );
    let pixels = floor_pixels(&frame);
    let (amb_on, amb_off) = (
        corner_hdr(&mut r, false, 0.5, true),
        corner_hdr(&mut r, false, 0.5, false),
    );
    let (both_on, both_off) = (
        corner_hdr(&mut r, true, 0.5, true),
        corner_hdr(&mut r, true, 0.5, false),
    );
    let mut ambient_loss = 0.0f32;
    let mut worst = 0.0f32;
    for &(i, _) in &pixels {
        let lost_ambient = amb_off[i][1] - amb_on[i][1];
        let lost_both = both_off[i][1] - both_on[i][1];
        ambient_loss += lost_ambient;
        // what AO takes from the lit frame is exactly what it takes from its ambient
        worst = worst.max((lost_both - lost_ambient).abs() / amb_off[i][1].max(1e-3));
    }
    ambient_loss /= pixels.len() as f32;
    let ambient_mean =
        pixels.iter().map(|&(i, _)| amb_off[i][1]).sum::<f32>() / pixels.len() as f32;
    assert!(
        ambient_loss > 0.05 * ambient_mean,
        "AO darkens the ambient light near the corner: lost {ambient_loss} of {ambient_mean}"
    );
    assert!(
        worst < 0.02,
        "AO changed the direct light by up to {worst} of the ambient"
    );
    // and direct light alone is untouched: the pass does not even run
    let (lit_on, lit_off) = (
        corner_hdr(&mut r, true, 0.0, true),
        corner_hdr(&mut r, true, 0.0, false),
    );
    assert_eq!(lit_on, lit_off);
}

#[test]
fn the_pass_says_why_it_skips() {
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let s = corner(Vec3::new(2.2, 1.6, 2.2), Vec3::new(0.3, 0.2, 0.0));
    let reason = |r: &mut HeadlessRenderer, view: ViewSettings| {
        let stats = r
            .render(&FrameData::from_scene(&s, W, H, view))
            .expect("frame renders");
        let p = stats
            .passes
            .iter()
            .find(|p| p.name == "ssao_gtao")
            .expect("the ssao pass is listed");
        (p.ran, p.reason.clone(), stats.ambient_occlusion.mode)
    };
    let lit = settings(DebugView::Final, ssao(R));
    assert_eq!(reason(&mut r, lit), (true, None, "ssao"));
    let dark = ViewSettings {
        ambient: Vec3::ZERO,
        ..lit
    };
    let (ran, why, mode) = reason(&mut r, dark);
    assert!(!ran && mode == "off");
    assert_eq!(
        why.as_deref(),
        Some("nothing for AO to attenuate: no ambient light, no environment and no lightmaps")
    );
    let off = AmbientOcclusion {
        mode: AoMode::Off,
        ..ssao(R)
    };
    assert_eq!(
        reason(&mut r, settings(DebugView::Final, off)).1.as_deref(),
        Some("ambient occlusion is off")
    );
    // the default, `auto`: SSAO on a hardware GPU, off with its reason on a CPU adapter
    assert_eq!(AmbientOcclusion::DEFAULT.mode, AoMode::Auto);
    assert_eq!(AoMode::Auto.resolve(false), AoMode::Ssao);
    assert_eq!(AoMode::Auto.resolve(true), AoMode::Off);
    let auto = settings(DebugView::Final, AmbientOcclusion::DEFAULT);
    let (ran, why, _) = reason(&mut r, auto);
    if ctx.is_cpu() {
        assert!(
            !ran && why.as_deref().unwrap_or("").contains("CPU adapter"),
            "{why:?}"
        );
    } else {
        assert!(ran, "auto runs SSAO on a hardware GPU");
    }
    let forward = ViewSettings {
        lighting: LightingMethod::ForwardNaive,
        ..lit
    };
    assert!(
        reason(&mut r, forward)
            .1
            .unwrap()
            .contains("no G-buffer normals")
    );
    // a radius set around the checks: skipped with the error, never a NaN pixel
    let bad = ViewSettings {
        ambient_occlusion: AmbientOcclusion {
            radius: f32::NAN,
            ..ssao(R)
        },
        ..lit
    };
    let (ran, why, _) = reason(&mut r, bad);
    assert!(!ran && why.unwrap().contains("radius"));
}

#[test]
fn bad_settings_are_typed_errors() {
    assert_eq!(
        AmbientOcclusion::ssao(-1.0, AoQuality::Low),
        Err(AoError::Radius(-1.0))
    );
    assert!(matches!(
        AmbientOcclusion::ssao(f32::NAN, AoQuality::Low),
        Err(AoError::Radius(r)) if r.is_nan()
    ));
    let e = AoQuality::parse("extreme").unwrap_err().to_string();
    assert!(e.contains("extreme") && e.contains("ultra"), "{e}");
    assert!(AoMode::parse("hbao").is_err());
    assert_eq!(AoQuality::High.slices_steps(), (3, 8));
}

#[test]
fn ssao_is_near_the_ray_traced_reference_and_mae_fails_without_ao() {
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let s = corner(Vec3::new(2.2, 1.6, 2.2), Vec3::new(0.3, 0.2, 0.0));
    let frame = FrameData::from_scene(&s, W, H, settings(DebugView::Ao, ssao(R)));
    let trace = lamplight::trace::TraceScene::build(&frame);
    let reference = lamplight::reference::render_ao_aov(&trace, &frame, R, 128, 1).unwrap();
    let ao = ao_image(&mut r, &s, ssao(R));
    let grey = |v: &[f32]| lamplight::hdr::HdrImage {
        width: W,
        height: H,
        pixels: v.iter().map(|&x| [x; 3]).collect(),
    };
    let reference = grey(&reference);
    let mae = |img: &[f32]| {
        lamplight::metrics::mae(&grey(img), &reference)
            .unwrap()
            .covered_mean
    };
    // without the effect: every pixel 1 where the reference sees a surface
    let ones: Vec<f32> = reference
        .pixels
        .iter()
        .map(|p| (p[0] > 0.0) as u8 as f32)
        .collect();
    let no_ao = mae(&ones);
    // the gate: within 0.05 of the reference, and at most half the error of no AO
    let passes = |e: f32| e <= 0.05 && e <= 0.5 * no_ao as f32;
    let e = mae(&ao);
    assert!(
        passes(e as f32),
        "SSAO vs ray-traced AO: MAE {e:.4} (no AO: {no_ao:.4})"
    );
    assert!(
        !passes(no_ao as f32),
        "AO forced to 1 must fail: MAE {no_ao}"
    );
    let black = mae(&vec![0.0; ao.len()]);
    assert!(!passes(black as f32), "black must fail: MAE {black}");
    // and a colour image is refused
    let mut colour = grey(&ao);
    colour.pixels[0] = [0.1, 0.2, 0.3];
    assert!(lamplight::metrics::mae(&colour, &reference).is_err());
}

#[test]
fn a_still_view_accumulates_ao_and_a_moved_camera_or_object_starts_over() {
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let eye = Vec3::new(2.2, 1.6, 2.2);
    let s = corner(eye, Vec3::new(0.3, 0.2, 0.0));
    let frame = FrameData::from_scene(&s, W, H, settings(DebugView::Ao, ssao(R)));
    let trace = lamplight::trace::TraceScene::build(&frame);
    let reference = lamplight::reference::render_ao_aov(&trace, &frame, R, 128, 1).unwrap();
    let render = |r: &mut HeadlessRenderer, f: &FrameData| {
        let stats = r.render(f).expect("frame renders");
        let img = r.read_image().expect("readback");
        let v: Vec<f32> = img.pixels().map(|p| p[0] as f32 / 255.0).collect();
        (stats.ambient_occlusion.accumulated_frames, v)
    };
    let (n0, first) = render(&mut r, &frame);
    let mut counts = vec![n0];
    let mut last = first.clone();
    for _ in 0..19 {
        let (n, v) = render(&mut r, &frame);
        counts.push(n);
        last = v;
    }
    assert_eq!(
        counts,
        (0..20).collect::<Vec<u32>>(),
        "one more frame each time"
    );
    assert_ne!(first, last, "the history changes the result");
    let covered: Vec<usize> = (0..reference.len())
        .filter(|&i| reference[i] > 0.0)
        .collect();
    let mae = |v: &[f32]| {
        covered
            .iter()
            .map(|&i| (v[i] - reference[i]).abs())
            .sum::<f32>()
            / covered.len() as f32
    };
    // the running average over turned patterns converges, it does not drift
    let (e0, e19) = (mae(&first), mae(&last));
    assert!(
        e19 <= e0 + 0.002,
        "accumulated MAE {e19:.4} vs one frame {e0:.4}"
    );
    // and it is smoother: the mean step between horizontal neighbours on covered pixels
    let grain = |v: &[f32]| {
        let steps: Vec<f32> = covered
            .iter()
            .filter(|&&i| (i as u32 % W) + 1 < W && reference[i + 1] > 0.0)
            .map(|&i| (v[i + 1] - v[i]).abs())
            .collect();
        steps.iter().sum::<f32>() / steps.len() as f32
    };
    assert!(
        grain(&last) < grain(&first),
        "accumulated grain {} vs one frame {}",
        grain(&last),
        grain(&first)
    );
    // a camera move starts over, and holding the new view accumulates again
    let moved = corner(eye + Vec3::new(0.05, 0.0, 0.0), Vec3::new(0.3, 0.2, 0.0));
    let moved = FrameData::from_scene(&moved, W, H, settings(DebugView::Ao, ssao(R)));
    assert_eq!(render(&mut r, &moved).0, 0);
    assert_eq!(render(&mut r, &moved).0, 1);
    // so does a change to the geometry (a new instances generation) under the same camera
    let mut changed = moved.clone();
    changed.instances_generation = lamplight::frame::next_generation();
    assert_eq!(render(&mut r, &changed).0, 0);
    // and a different preset
    let ultra = FrameData::from_scene(
        &corner(eye + Vec3::new(0.05, 0.0, 0.0), Vec3::new(0.3, 0.2, 0.0)),
        W,
        H,
        settings(
            DebugView::Ao,
            AmbientOcclusion::ssao(R, AoQuality::Ultra).expect("valid"),
        ),
    );
    assert_eq!(render(&mut r, &ultra).0, 0);
}
