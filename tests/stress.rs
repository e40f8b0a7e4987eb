//! The whole renderer under extreme numbers: every lighting method and every debug view,
//! on the real driver, with NaN/inf/1e30 transforms, zero and negative scales,
//! degenerate triangles, lights with zero/NaN/huge range and intensity, spot cones of 0°
//! and 180°, a camera inside an object, a 1e-6 near plane, geometry 1e9 away, and the
//! scene 100 km from the origin. Every lit frame's HDR target is counted for NaN and
//! infinite pixels by the `nonfinite_count` compute pass: there must be none, nothing
//! may fail, and each ignored entity must be a warning in the stats.

mod common;

#[allow(dead_code)]
#[path = "../examples/custom_pass.rs"]
mod example;

use common::*;
use glam::{Mat4, Quat, Vec3};
use lamplight::frame::{DebugView, FrameData, LightData, LightingMethod, ViewData, ViewSettings};
use lamplight::render::HeadlessRenderer;
use lamplight::render::renderer::implemented;
use lamplight::render::sanitize::{EntityKind, SanitizeReason};
use lamplight::scene::{LightKind, Material, MeshData, Scene, SceneLight};
use std::sync::Arc;

const W: u32 = 48;
const H: u32 = 32;

fn point(intensity: f32, range: f32) -> LightKind {
    LightKind::Point {
        color: Vec3::ONE,
        intensity,
        range,
        radius: 0.0,
    }
}

fn spot(outer: f32) -> LightKind {
    LightKind::Spot {
        color: Vec3::ONE,
        intensity: 50.0,
        range: 20.0,
        inner_angle: 0.0,
        outer_angle: outer,
        radius: 0.0,
    }
}

fn light(kind: LightKind, world: Mat4) -> SceneLight {
    SceneLight {
        name: "l".into(),
        kind,
        world,
    }
}

/// A floor, a box and a sliver on it, a point, a spot and a sun.
fn base() -> Scene {
    let mut s = two_boxes(Material::default());
    s.cameras = vec![camera_looking_at(
        Vec3::new(3.0, 2.5, 4.0),
        Vec3::new(0.0, 0.5, 0.0),
        60.0,
    )];
    s.lights.push(light(
        spot(0.5),
        Mat4::from_rotation_translation(Quat::from_rotation_x(-1.2), Vec3::new(0.0, 3.0, 1.0)),
    ));
    s.lights.push(light(
        LightKind::Directional {
            color: Vec3::ONE,
            illuminance: 3.0,
        },
        Mat4::from_rotation_x(-0.9),
    ));
    s
}

fn mesh(positions: Vec<[f32; 3]>, indices: Vec<u32>) -> MeshData {
    MeshData::new("m", positions, None, None, indices)
}

/// Expected warnings: (kind, reason) pairs that must appear in the stats.
type Expect = Vec<(EntityKind, SanitizeReason)>;

/// Each stressor: a name, and a function building its frame from a fresh base scene.
fn stressors() -> Vec<(
    &'static str,
    Box<dyn Fn(ViewSettings) -> (FrameData, Expect)>,
)> {
    use EntityKind::*;
    use SanitizeReason::*;
    let scene_frame = |f: fn(&mut Scene), expect: Expect| {
        Box::new(move |v: ViewSettings| {
            let mut s = base();
            f(&mut s);
            (FrameData::from_scene(&s, W, H, v), expect.clone())
        }) as Box<dyn Fn(ViewSettings) -> (FrameData, Expect)>
    };
    let with_light = |l: LightData, expect: Expect| {
        Box::new(move |v: ViewSettings| {
            let mut f = FrameData::from_scene(&base(), W, H, v);
            let mut lights = (*f.lights).clone();
            lights.push(l);
            f.lights = Arc::new(lights);
            (f, expect.clone())
        }) as Box<dyn Fn(ViewSettings) -> (FrameData, Expect)>
    };
    let ok = LightData::new(
        &point(10.0, 10.0),
        &Mat4::from_translation(Vec3::new(0.5, 1.0, 0.5)),
    );
    vec![
        ("base", scene_frame(|_| {}, vec![])),
        (
            "nan-transform",
            scene_frame(
                |s| {
                    add(
                        s,
                        unit_box(),
                        Material::default(),
                        Mat4::from_translation(Vec3::NAN),
                    );
                },
                vec![(Instance, NonFiniteTransform)],
            ),
        ),
        (
            "inf-transform",
            scene_frame(
                |s| {
                    add(
                        s,
                        unit_box(),
                        Material::default(),
                        Mat4::from_scale(Vec3::splat(f32::INFINITY)),
                    );
                },
                vec![(Instance, NonFiniteTransform)],
            ),
        ),
        (
            "1e30-transform",
            scene_frame(
                |s| {
                    add(
                        s,
                        unit_box(),
                        Material::default(),
                        Mat4::from_scale(Vec3::splat(1e30)),
                    );
                },
                vec![(Instance, OutOfRange)],
            ),
        ),
        (
            "zero-scale",
            scene_frame(
                |s| {
                    add(
                        s,
                        unit_box(),
                        Material::default(),
                        Mat4::from_scale(Vec3::ZERO),
                    );
                },
                vec![],
            ),
        ),
        (
            "flat-scale",
            scene_frame(
                |s| {
                    add(
                        s,
                        unit_box(),
                        Material::default(),
                        Mat4::from_scale_rotation_translation(
                            Vec3::new(1.0, 0.0, 1.0),
                            Quat::IDENTITY,
                            Vec3::new(0.0, 0.3, 0.0),
                        ),
                    );
                },
                vec![],
            ),
        ),
        (
            "negative-scale",
            scene_frame(
                |s| {
                    add(
                        s,
                        unit_box(),
                        Material::default(),
                        Mat4::from_scale_rotation_translation(
                            Vec3::new(-1.0, 1.0, 1.0),
                            Quat::IDENTITY,
                            Vec3::new(1.0, 0.5, 0.0),
                        ),
                    );
                    add(
                        s,
                        unit_box(),
                        Material::default(),
                        Mat4::from_scale_rotation_translation(
                            Vec3::splat(-0.5),
                            Quat::IDENTITY,
                            Vec3::new(-1.0, 0.5, 0.0),
                        ),
                    );
                },
                vec![],
            ),
        ),
        (
            "degenerate-triangles",
            scene_frame(
                |s| {
                    // Repeated corners, collinear corners, and a 1e-7-wide sliver 10 m long.
                    let m = mesh(
                        vec![
                            [0.0, 0.5, 0.0],
                            [0.0, 0.5, 0.0],
                            [1.0, 0.5, 0.0],
                            [2.0, 0.5, 0.0],
                            [-5.0, 0.2, 0.0],
                            [5.0, 0.2, 0.0],
                            [5.0, 0.2, 1e-7],
                        ],
                        vec![0, 1, 2, 0, 2, 3, 4, 5, 6, 4, 6, 5],
                    );
                    add(s, m, Material::default(), Mat4::IDENTITY);
                },
                vec![],
            ),
        ),
        (
            "zero-area-mesh",
            scene_frame(
                |s| {
                    add(
                        s,
                        mesh(vec![[0.3, 0.3, 0.3]; 3], vec![0, 1, 2]),
                        Material::default(),
                        Mat4::IDENTITY,
                    );
                },
                vec![],
            ),
        ),
        (
            "light-zero-range",
            with_light(LightData { range: 0.0, ..ok }, vec![(Light, InvalidRange)]),
        ),
        (
            "light-nan-range",
            with_light(
                LightData {
                    range: f32::NAN,
                    ..ok
                },
                vec![(Light, InvalidRange)],
            ),
        ),
        (
            "light-huge-range",
            with_light(LightData { range: 1e30, ..ok }, vec![(Light, Clamped)]),
        ),
        (
            "light-inf-range",
            with_light(
                LightData {
                    range: f32::INFINITY,
                    ..ok
                },
                vec![(Light, Clamped)],
            ),
        ),
        (
            "light-zero-intensity",
            with_light(
                LightData {
                    radiance: Vec3::ZERO,
                    ..ok
                },
                vec![],
            ),
        ),
        (
            "light-nan-intensity",
            with_light(
                LightData {
                    radiance: Vec3::NAN,
                    ..ok
                },
                vec![(Light, NonFiniteIntensity)],
            ),
        ),
        (
            "light-huge-intensity",
            with_light(
                LightData {
                    radiance: Vec3::splat(1e30),
                    ..ok
                },
                vec![(Light, Clamped)],
            ),
        ),
        (
            "light-1e6-candela",
            with_light(
                LightData {
                    radiance: Vec3::splat(1e6),
                    ..ok
                },
                vec![],
            ),
        ),
        (
            "light-nan-position",
            with_light(
                LightData {
                    position: Vec3::NAN,
                    ..ok
                },
                vec![(Light, NonFiniteTransform)],
            ),
        ),
        (
            "light-on-surface",
            with_light(
                LightData {
                    position: Vec3::new(0.3, 0.0, 0.3),
                    ..ok
                },
                vec![],
            ),
        ),
        (
            "light-on-box-face",
            with_light(
                LightData {
                    position: Vec3::new(0.0, 1.0, 0.0),
                    ..ok
                },
                vec![],
            ),
        ),
        // A 0° cone lights nothing (its cosines coincide in f32): ignored, with a warning.
        (
            "spot-0deg",
            scene_frame(
                |s| {
                    s.lights.push(light(
                        spot(0.0),
                        Mat4::from_rotation_translation(
                            Quat::from_rotation_x(-1.5),
                            Vec3::new(0.0, 2.0, 0.0),
                        ),
                    ))
                },
                vec![(Light, InvalidCone)],
            ),
        ),
        (
            "spot-180deg",
            scene_frame(
                |s| {
                    s.lights.push(light(
                        spot(std::f32::consts::PI),
                        Mat4::from_translation(Vec3::new(0.0, 2.0, 0.0)),
                    ))
                },
                vec![],
            ),
        ),
        (
            "spot-bad-cone",
            with_light(
                LightData {
                    ty: lamplight::frame::LightType::Spot,
                    cos_inner: 0.5,
                    cos_outer: 0.9,
                    ..ok
                },
                vec![(Light, InvalidCone)],
            ),
        ),
        (
            "camera-inside-box",
            scene_frame(
                |s| {
                    s.cameras[0] =
                        camera_looking_at(Vec3::new(0.0, 0.5, 0.0), Vec3::new(1.0, 0.4, 0.3), 60.0)
                },
                vec![],
            ),
        ),
        (
            "near-1e-6-far-1e9",
            scene_frame(
                |s| {
                    s.cameras[0].znear = 1e-6;
                    let eye = s.cameras[0].world.w_axis.truncate();
                    add(
                        s,
                        plane(1e8),
                        Material::default(),
                        Mat4::from_translation(Vec3::new(0.0, -1e6, -1e9) + eye),
                    );
                },
                vec![],
            ),
        ),
        (
            "100km-from-origin",
            scene_frame(
                |s| {
                    let shift = Mat4::from_translation(Vec3::new(1e5, 0.0, -1e5));
                    for i in &mut s.instances {
                        i.world = shift * i.world;
                    }
                    for l in &mut s.lights {
                        l.world = shift * l.world;
                    }
                    for c in &mut s.cameras {
                        c.world = shift * c.world;
                    }
                },
                vec![],
            ),
        ),
        (
            "nan-camera",
            Box::new(|v: ViewSettings| {
                let mut f = FrameData::from_scene(&base(), W, H, v);
                f.view = ViewData::new(Mat4::from_translation(Vec3::NAN), 1.0, 0.1, W, H, v);
                (f, vec![(View, NonFiniteTransform)])
            }),
        ),
        (
            "zero-fov-camera",
            Box::new(|v: ViewSettings| {
                let mut f = FrameData::from_scene(&base(), W, H, v);
                f.view = ViewData::new(f.view.world_from_view, 0.0, 0.0, W, H, v);
                (
                    f,
                    vec![(View, InvalidProjection), (View, InvalidProjection)],
                )
            }),
        ),
    ]
}

fn methods() -> Vec<LightingMethod> {
    LightingMethod::ALL
        .into_iter()
        .filter(|m| implemented(*m))
        .collect()
}

#[test]
fn stress_every_method_and_view_renders_without_nan_or_inf() {
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    r.keep_hdr(true);
    let mut failures = Vec::new();
    let mut frames = 0;
    let mut counted_pixels = 0u64;
    for (name, build) in stressors() {
        for method in methods() {
            for view in DebugView::ALL {
                // Debug views do not depend on the method: each view once, the lit
                // ones under every method.
                let lit = matches!(view, DebugView::Final | DebugView::LightHeatmap);
                if !lit && method != LightingMethod::DeferredNaive {
                    continue;
                }
                let settings = ViewSettings {
                    lighting: method,
                    debug_view: view,
                    count_nonfinite: true,
                    ..Default::default()
                };
                let (frame, expect) = build(settings);
                let label = format!("{name} / {} / {}", method.name(), view.name());
                let stats = match r.render(&frame) {
                    Ok(s) => s,
                    Err(e) => {
                        failures.push(format!("{label}: {e}"));
                        continue;
                    }
                };
                frames += 1;
                for (kind, reason) in &expect {
                    let n = stats
                        .ignored_entities
                        .iter()
                        .filter(|w| w.kind == *kind && w.reason == *reason)
                        .count();
                    let want = expect.iter().filter(|e| e == &&(*kind, *reason)).count();
                    if n != want {
                        failures.push(format!(
                            "{label}: {want} warnings {kind:?}/{reason:?} expected, got {:?}",
                            stats.ignored_entities
                        ));
                    }
                }
                if expect.is_empty() && !stats.ignored_entities.is_empty() {
                    failures.push(format!(
                        "{label}: unexpected warnings {:?}",
                        stats.ignored_entities
                    ));
                }
                if lit {
                    match stats.nonfinite_pixels {
                        Some(0) => counted_pixels += (W * H) as u64,
                        Some(n) => {
                            failures.push(format!("{label}: {n} NaN/inf pixels in the HDR target"))
                        }
                        None => failures.push(format!("{label}: no NaN count in the stats")),
                    }
                }
            }
        }
    }
    eprintln!("{frames} frames, {counted_pixels} HDR pixels counted");
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// The counter itself: a fog pass whose colour is NaN (or infinite) poisons
/// the pixels it covers, and the count sees them; without it, none.
#[test]
fn stress_nonfinite_counter_sees_poisoned_pixels() {
    use lamplight::render::graph::InsertPoint;
    let ctx = gpu();
    let (w, h) = (96u32, 64u32);
    let mut frame = example::arena_frame(w, h);
    frame.view.settings.count_nonfinite = true;
    let mut clean = HeadlessRenderer::new(&ctx);
    let stats = clean.render(&frame).unwrap();
    assert_eq!(stats.nonfinite_pixels, Some(0));
    assert!(
        stats.pass("nonfinite_count").unwrap().ran,
        "{:?}",
        stats.passes
    );
    for colour in [f32::NAN, f32::INFINITY] {
        let mut r = HeadlessRenderer::new(&ctx);
        r.renderer.add_pass(
            InsertPoint::AfterLighting,
            Box::new(example::DepthFog::new(0.0, 0.5, [colour, 0.2, 0.2])),
        );
        let stats = r.render(&frame).unwrap();
        let n = stats.nonfinite_pixels.expect("counted");
        assert!(
            n > (w * h / 4) as u64 && n <= (w * h) as u64,
            "{colour}: {n} of {}",
            w * h
        );
    }
    // Not asked: not run, nothing reported.
    frame.view.settings.count_nonfinite = false;
    let stats = clean.render(&frame).unwrap();
    assert_eq!(stats.nonfinite_pixels, None);
    assert!(!stats.pass("nonfinite_count").unwrap().ran);
}
