//! Shadow maps against the reference's shadow rays: per-pixel visibility (acne and
//! leaks as fractions of receiver pixels), a sweep of light elevation, distance from
//! the origin, near/far ratio and contact, caching, skipping and capacity.

mod common;

use common::{camera_looking_at, gpu, plane, save_image, unit_box};
use glam::{Mat4, Quat, Vec3};
use lamplight::frame::{FrameData, ShadowFilter, ShadowSettings, ViewSettings};
use lamplight::hdr::HdrImage;
use lamplight::metrics::Which;
use lamplight::metrics::visibility::{
    VisibilityReport, compare_visibility, mismatch_image, visibility,
};
use lamplight::reference::{Effects, ReferenceSettings, render_reference};
use lamplight::render::{HeadlessRenderer, ShadowMapState};
use lamplight::scene::{LightKind, Material, Scene, SceneInstance, SceneLight};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

const W: u32 = 160;
const H: u32 = 120;
/// Receivers: pixels the light reaches with at least this share of the brightest one.
const RECEIVER: f32 = 1e-3;

fn material(c: [f32; 3]) -> Material {
    Material {
        name: "m".into(),
        base_color: [c[0], c[1], c[2], 1.0],
        base_color_texture: None,
        metallic: 0.0,
        roughness: 0.8,
        emissive: [0.0; 3],
        ..Default::default()
    }
}

/// A floor with a box standing on it (contact), a floating box and a thin slab, all
/// scaled by `scale` and moved by `offset`; one light.
fn caster_scene(mut light: LightKind, light_world: Mat4, scale: f32, offset: Vec3) -> Scene {
    match &mut light {
        // Same irradiance at every scale: the HDR target is f16.
        LightKind::Point {
            range,
            radius,
            intensity,
            ..
        }
        | LightKind::Spot {
            range,
            radius,
            intensity,
            ..
        } => {
            *range *= scale;
            *radius *= scale;
            *intensity *= scale * scale;
        }
        LightKind::Directional { .. } => {}
    }
    let mut scene = Scene::default();
    let floor = scene.assets.add_mesh(plane(12.0));
    let cube = scene.assets.add_mesh(unit_box());
    let grey = scene.assets.add_material(material([0.7, 0.7, 0.7]));
    let red = scene.assets.add_material(material([0.8, 0.3, 0.2]));
    let place = |m: Mat4| Mat4::from_translation(offset) * Mat4::from_scale(Vec3::splat(scale)) * m;
    let mut add = |name: &str, mesh, material, world| {
        scene.instances.push(SceneInstance {
            name: name.into(),
            mesh,
            material,
            world,
        })
    };
    add("floor", floor, grey, place(Mat4::IDENTITY));
    add(
        "standing box",
        cube,
        red,
        place(
            Mat4::from_translation(Vec3::new(-1.5, 0.75, 0.0))
                * Mat4::from_scale(Vec3::new(1.0, 1.5, 1.0)),
        ),
    );
    add(
        "floating box",
        cube,
        red,
        place(
            Mat4::from_translation(Vec3::new(1.5, 1.2, 0.5))
                * Mat4::from_rotation_y(0.6)
                * Mat4::from_scale(Vec3::splat(0.8)),
        ),
    );
    add(
        "slab",
        cube,
        grey,
        place(
            Mat4::from_translation(Vec3::new(0.2, 0.6, -2.0))
                * Mat4::from_scale(Vec3::new(2.0, 0.05, 0.6)),
        ),
    );
    scene.lights.push(SceneLight {
        name: "light".into(),
        kind: light,
        world: Mat4::from_translation(offset) * Mat4::from_scale(Vec3::splat(scale)) * light_world,
    });
    let mut cam = camera_looking_at(
        offset + Vec3::new(0.0, 6.0, 7.0) * scale,
        offset + Vec3::new(0.0, 0.3, -0.3) * scale,
        55.0,
    );
    cam.znear = 0.1 * scale;
    scene.cameras.push(cam);
    scene
}

fn looking(pos: Vec3, target: Vec3) -> Mat4 {
    let dir = (target - pos).normalize();
    Mat4::from_translation(pos) * Mat4::from_quat(Quat::from_rotation_arc(Vec3::NEG_Z, dir))
}

fn spot(radius: f32) -> (LightKind, Mat4) {
    (
        LightKind::Spot {
            color: Vec3::ONE,
            intensity: 60.0,
            range: 30.0,
            inner_angle: 0.5,
            outer_angle: 0.9,
            radius,
        },
        looking(Vec3::new(4.0, 3.5, 3.0), Vec3::new(-0.5, 0.0, -0.5)),
    )
}

fn point(radius: f32) -> (LightKind, Mat4) {
    (
        LightKind::Point {
            color: Vec3::ONE,
            intensity: 40.0,
            range: 30.0,
            radius,
        },
        Mat4::from_translation(Vec3::new(2.5, 3.0, 2.0)),
    )
}

/// A sun `elevation_deg` above the horizon.
fn sun(elevation_deg: f32) -> (LightKind, Mat4) {
    let e = elevation_deg.to_radians();
    let dir = Vec3::new(-e.cos() * 0.8, -e.sin(), -e.cos() * 0.6).normalize();
    (
        LightKind::Directional {
            color: Vec3::ONE,
            illuminance: 3.0,
        },
        Mat4::from_quat(Quat::from_rotation_arc(Vec3::NEG_Z, dir)),
    )
}

fn view(filter: ShadowFilter) -> ViewSettings {
    let mut s = ViewSettings {
        ambient: Vec3::ZERO,
        ..Default::default()
    };
    s.shadows.filter = filter;
    s
}

/// Generations unique across the test's frames (equal generations promise equal data).
fn generation() -> u64 {
    static NEXT: AtomicU64 = AtomicU64::new(1000);
    NEXT.fetch_add(1, Ordering::Relaxed)
}

/// The frame with every light's shadows set to `shadows`.
fn frame(scene: &Scene, settings: ViewSettings, shadows: ShadowSettings) -> FrameData {
    let mut f = FrameData::from_scene(scene, W, H, settings);
    for l in Arc::make_mut(&mut f.lights) {
        l.shadows = shadows;
    }
    f.lights_generation = generation();
    f.instances_generation = generation();
    f
}

struct Pair {
    shadowed: HdrImage,
    unshadowed: HdrImage,
}

fn gpu_pair(r: &mut HeadlessRenderer, scene: &Scene, settings: ViewSettings, res: u32) -> Pair {
    let on = frame(scene, settings, ShadowSettings::on(res));
    let stats = r.render(&on).unwrap();
    assert!(
        stats
            .shadow_maps
            .iter()
            .any(|m| m.state != ShadowMapState::Skipped),
        "some shadow map must be sampled: {:?}",
        stats.shadow_maps
    );
    let shadowed = r.read_hdr().unwrap();
    r.render(&frame(scene, settings, ShadowSettings::OFF))
        .unwrap();
    Pair {
        shadowed,
        unshadowed: r.read_hdr().unwrap(),
    }
}

fn reference_pair(scene: &Scene, settings: ViewSettings, effects: Effects, spp: u32) -> Pair {
    let f = frame(scene, settings, ShadowSettings::OFF);
    let s = ReferenceSettings {
        spp,
        effects,
        ..Default::default()
    };
    let shadowed = render_reference(&f, &s, false).unwrap();
    let unshadowed = render_reference(
        &f,
        &ReferenceSettings {
            effects: Effects {
                shadows: false,
                ..effects
            },
            ..s
        },
        false,
    )
    .unwrap();
    Pair {
        shadowed,
        unshadowed,
    }
}

fn hard() -> Effects {
    Effects {
        shadows: true,
        ..Default::default()
    }
}

/// GPU against reference visibility; saves the mismatch picture and the shadowed frame.
fn compare(name: &str, gpu: &Pair, reference: &Pair) -> VisibilityReport {
    let rep = compare_visibility(
        &gpu.shadowed,
        &gpu.unshadowed,
        &reference.shadowed,
        &reference.unshadowed,
        RECEIVER,
    )
    .unwrap();
    let t = visibility(&gpu.shadowed, &gpu.unshadowed, RECEIVER, Which::Test).unwrap();
    let r = visibility(
        &reference.shadowed,
        &reference.unshadowed,
        RECEIVER,
        Which::Reference,
    )
    .unwrap();
    save_image(
        &format!("shadows_{name}_mismatch"),
        &mismatch_image(&t, &r, W, H),
    );
    save_image(&format!("shadows_{name}"), &gpu.shadowed.to_display(1.0));
    save_image(
        &format!("shadows_{name}_reference"),
        &reference.shadowed.to_display(1.0),
    );
    eprintln!(
        "{name}: {} receivers, {} shadowed in truth, acne {:.3}%, leaks {:.3}%",
        rep.receivers,
        rep.shadowed_in_truth,
        100.0 * rep.acne_fraction(),
        100.0 * rep.leak_fraction()
    );
    rep
}

fn assert_matches(name: &str, rep: &VisibilityReport) {
    assert!(
        rep.receivers > (W * H / 4) as usize,
        "{name}: too few receivers: {rep:?}"
    );
    assert!(
        rep.shadowed_in_truth > rep.receivers / 100,
        "{name}: the scene must hold shadows: {rep:?}"
    );
    assert!(
        rep.mismatch_fraction() <= 0.01,
        "{name}: acne {:.3}% + leaks {:.3}% > 1% of receivers",
        100.0 * rep.acne_fraction(),
        100.0 * rep.leak_fraction()
    );
}

#[test]
fn hard_shadows_match_shadow_rays_for_every_light_type() {
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    r.keep_hdr(true);
    for (name, (kind, world)) in [
        ("spot", spot(0.0)),
        ("point", point(0.0)),
        ("sun", sun(40.0)),
    ] {
        let scene = caster_scene(kind, world, 1.0, Vec3::ZERO);
        for filter in [ShadowFilter::Hard, ShadowFilter::Pcf] {
            let g = gpu_pair(&mut r, &scene, view(filter), 1024);
            let reference = reference_pair(&scene, view(filter), hard(), 1);
            let rep = compare(&format!("{name}_{}", filter.name()), &g, &reference);
            assert_matches(&format!("{name} {}", filter.name()), &rep);
        }
    }
}

/// GPU (PCF, the default for lights without a radius) against shadow rays.
fn check_case(r: &mut HeadlessRenderer, name: &str, scene: &Scene) -> VisibilityReport {
    check_against(r, name, scene, scene)
}

/// `scene` on the GPU against shadow rays in `truth` (the same view of the same shapes).
fn check_against(
    r: &mut HeadlessRenderer,
    name: &str,
    scene: &Scene,
    truth: &Scene,
) -> VisibilityReport {
    let settings = view(ShadowFilter::Auto);
    let g = gpu_pair(r, scene, settings, 1024);
    let rep = compare(name, &g, &reference_pair(truth, settings, hard(), 1));
    assert!(
        g.shadowed
            .pixels
            .iter()
            .all(|p| p.iter().all(|c| c.is_finite())),
        "{name}: non-finite pixels"
    );
    rep
}

#[test]
fn sweep_light_elevation() {
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    r.keep_hdr(true);
    for e in [1.0, 5.0, 15.0, 30.0, 60.0, 89.0] {
        let (kind, world) = sun(e);
        let scene = caster_scene(kind, world, 1.0, Vec3::ZERO);
        let rep = check_case(&mut r, &format!("elevation_{e}"), &scene);
        assert!(
            rep.mismatch_fraction() <= 0.01,
            "elevation {e}°: acne {:.3}% leaks {:.3}%",
            100.0 * rep.acne_fraction(),
            100.0 * rep.leak_fraction()
        );
    }
}

/// The truth is the reference at the origin: its f32 tracer itself loses shadows at
/// 100 km (rays start centimetres off the surface there), while the scene's shapes and
/// the view relative to them are the same at every offset.
#[test]
fn sweep_distance_from_origin() {
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    r.keep_hdr(true);
    for d in [0.0, 1.0e3, 1.0e4, 1.0e5] {
        for (name, (kind, world)) in [
            ("spot", spot(0.0)),
            ("point", point(0.0)),
            ("sun", sun(35.0)),
        ] {
            let offset = Vec3::new(d, 0.1 * d, -0.7 * d);
            let scene = caster_scene(kind, world, 1.0, offset);
            let truth = caster_scene(kind, world, 1.0, Vec3::ZERO);
            let rep = check_against(&mut r, &format!("offset_{name}_{d}"), &scene, &truth);
            assert!(
                rep.mismatch_fraction() <= 0.01,
                "{name} at {d} m: acne {:.3}% leaks {:.3}%",
                100.0 * rep.acne_fraction(),
                100.0 * rep.leak_fraction()
            );
        }
    }
}

#[test]
fn sweep_scene_scale_and_near_plane() {
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    r.keep_hdr(true);
    for scale in [1.0e-3, 1.0e-1, 1.0, 1.0e2, 1.0e4] {
        // near / distance to the scene from 1e-5 to 1e-1.
        for near in [1.0e-5, 1.0e-3, 1.0e-1] {
            for (name, (kind, world)) in [("spot", spot(0.0)), ("sun", sun(35.0))] {
                let mut scene = caster_scene(kind, world, scale, Vec3::ZERO);
                scene.cameras[0].znear = near * 9.0 * scale;
                let rep = check_case(&mut r, &format!("scale_{name}_{scale}_{near}"), &scene);
                assert!(
                    rep.mismatch_fraction() <= 0.01,
                    "{name} at scale {scale}, near {near}: acne {:.3}% leaks {:.3}%",
                    100.0 * rep.acne_fraction(),
                    100.0 * rep.leak_fraction()
                );
            }
        }
    }
}

fn flip_mean(test: &HdrImage, reference: &HdrImage) -> f64 {
    lamplight::metrics::flip(test, reference, 1.0).unwrap().mean
}

/// PCSS against a spherical area light sampled by shadow rays: closer than hard or
/// PCF shadows, and within the FLIP target.
#[test]
fn pcss_approaches_the_area_light_reference() {
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    r.keep_hdr(true);
    for (name, (kind, world)) in [("spot", spot(0.3)), ("point", point(0.3))] {
        let scene = caster_scene(kind, world, 1.0, Vec3::ZERO);
        let area = Effects {
            shadows: true,
            area_lights: true,
            ..Default::default()
        };
        let reference = reference_pair(&scene, view(ShadowFilter::Auto), area, 256);
        save_image(
            &format!("shadows_area_{name}_reference"),
            &reference.shadowed.to_display(1.0),
        );
        let mut flips = Vec::new();
        for filter in [ShadowFilter::Hard, ShadowFilter::Pcf, ShadowFilter::Auto] {
            let g = gpu_pair(&mut r, &scene, view(filter), 1024);
            save_image(
                &format!("shadows_area_{name}_{}", filter.name()),
                &g.shadowed.to_display(1.0),
            );
            let f = flip_mean(&g.shadowed, &reference.shadowed);
            eprintln!("{name} {}: FLIP {f:.4}", filter.name());
            flips.push(f);
        }
        assert!(
            flips[2] < flips[0] && flips[2] < flips[1],
            "{name}: PCSS must beat hard and PCF: {flips:?}"
        );
        assert!(flips[2] <= 0.05, "{name}: PCSS FLIP {} > 0.05", flips[2]);
    }
}

fn states(stats: &lamplight::render::FrameStats) -> Vec<(String, ShadowMapState)> {
    stats
        .shadow_maps
        .iter()
        .map(|m| (m.map.clone(), m.state))
        .collect()
}

#[test]
fn a_static_scene_reuses_its_maps_and_changes_render_them_again() {
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    r.keep_hdr(true);
    let (kind, world) = point(0.0);
    let mut scene = caster_scene(kind, world, 1.0, Vec3::ZERO);
    // Far outside the point light's range (30 m): not a caster of it.
    let far_box = scene.instances[1].clone();
    scene.instances.push(SceneInstance {
        name: "far box".into(),
        world: Mat4::from_translation(Vec3::new(80.0, 0.5, 0.0)),
        ..far_box
    });
    let mut f = frame(&scene, view(ShadowFilter::Auto), ShadowSettings::on(256));
    let first = r.render(&f).unwrap();
    assert!(first.pass("shadows").unwrap().ran);
    assert_eq!(first.shadow_maps.len(), 6, "{:?}", first.shadow_maps);
    assert!(
        first
            .shadow_maps
            .iter()
            .all(|m| m.state != ShadowMapState::Reused)
    );
    let rendered = first.shadow_maps_in(ShadowMapState::Rendered);
    assert!(rendered >= 3, "{:?}", first.shadow_maps);
    let image = r.read_hdr().unwrap();

    let second = r.render(&f).unwrap();
    assert_eq!(
        second.shadow_maps_in(ShadowMapState::Reused),
        rendered,
        "{:?}",
        second.shadow_maps
    );
    assert_eq!(second.shadow_maps_in(ShadowMapState::Rendered), 0);
    let pass = second.pass("shadows").unwrap();
    assert!(
        !pass.ran && pass.reason.as_deref().unwrap().contains("reused"),
        "{pass:?}"
    );
    assert_eq!(
        r.read_hdr().unwrap().pixels,
        image.pixels,
        "reused maps shade the same"
    );

    // Moving an object outside the light's volume keeps the maps.
    let n = f.instances.len();
    Arc::make_mut(&mut f.instances)[n - 1].world =
        Mat4::from_translation(Vec3::new(90.0, 0.5, 0.0));
    f.instances_generation = generation();
    let third = r.render(&f).unwrap();
    assert_eq!(
        states(&third),
        states(&second),
        "a change outside the volume keeps the maps"
    );

    // Moving a caster inside it renders again the maps whose frustum holds it; the
    // others keep theirs, and the image is a fresh renderer's.
    let inst = &mut Arc::make_mut(&mut f.instances)[2];
    inst.world = Mat4::from_translation(Vec3::new(0.3, 0.0, 0.0)) * inst.world;
    inst.bounds = inst
        .bounds
        .transformed(&Mat4::from_translation(Vec3::new(0.3, 0.0, 0.0)));
    f.instances_generation = generation();
    let fourth = r.render(&f).unwrap();
    let redrawn = fourth.shadow_maps_in(ShadowMapState::Rendered);
    assert!(redrawn >= 1, "{:?}", fourth.shadow_maps);
    assert_eq!(
        redrawn + fourth.shadow_maps_in(ShadowMapState::Reused),
        rendered,
        "{:?}",
        fourth.shadow_maps
    );
    let mut fresh = HeadlessRenderer::new(&ctx);
    fresh.keep_hdr(true);
    fresh.render(&f).unwrap();
    assert_eq!(
        r.read_hdr().unwrap().pixels,
        fresh.read_hdr().unwrap().pixels
    );

    // So does moving the light.
    Arc::make_mut(&mut f.lights)[0].position += Vec3::new(0.0, 0.2, 0.0);
    f.lights_generation = generation();
    let fifth = r.render(&f).unwrap();
    assert!(
        fifth.shadow_maps_in(ShadowMapState::Rendered) >= 3,
        "{:?}",
        fifth.shadow_maps
    );
}

#[test]
fn maps_are_skipped_with_their_reason() {
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    r.keep_hdr(true);
    let (kind, world) = spot(0.0);
    let scene = caster_scene(kind, world, 1.0, Vec3::ZERO);

    let stats = r
        .render(&frame(
            &scene,
            view(ShadowFilter::Auto),
            ShadowSettings::OFF,
        ))
        .unwrap();
    let pass = stats.pass("shadows").unwrap();
    assert!(
        !pass.ran && pass.reason.as_deref() == Some("no light casts shadows"),
        "{pass:?}"
    );

    let stats = r
        .render(&frame(
            &scene,
            view(ShadowFilter::Off),
            ShadowSettings::on(512),
        ))
        .unwrap();
    assert_eq!(stats.shadow_maps.len(), 1);
    assert!(
        stats.shadow_maps[0]
            .reason
            .as_deref()
            .unwrap()
            .contains("filter is off")
    );
    assert!(!stats.pass("shadows").unwrap().ran);

    // The light behind the camera, its cone away from the view.
    let mut away = scene.clone();
    away.lights[0].world = looking(Vec3::new(0.0, 6.0, 40.0), Vec3::new(0.0, 6.0, 80.0));
    let stats = r
        .render(&frame(
            &away,
            view(ShadowFilter::Auto),
            ShadowSettings::on(512),
        ))
        .unwrap();
    assert!(
        stats.shadow_maps[0]
            .reason
            .as_deref()
            .unwrap()
            .contains("outside the view"),
        "{:?}",
        stats.shadow_maps
    );

    // No caster in its range.
    let mut empty = scene.clone();
    empty.instances.truncate(0);
    let stats = r
        .render(&frame(
            &empty,
            view(ShadowFilter::Auto),
            ShadowSettings::on(512),
        ))
        .unwrap();
    assert!(
        stats.shadow_maps[0]
            .reason
            .as_deref()
            .unwrap()
            .contains("no shadow caster"),
        "{:?}",
        stats.shadow_maps
    );

    // Invalid lights are ignored before shadows are planned (a warning in the stats),
    // get no map, and shade no NaN.
    let mut f = frame(&scene, view(ShadowFilter::Auto), ShadowSettings::on(0));
    Arc::make_mut(&mut f.lights)[0].direction = Vec3::NAN;
    let stats = r.render(&f).unwrap();
    assert!(
        stats.ignored_entities.iter().any(|w| w.index == 0
            && w.reason == lamplight::render::sanitize::SanitizeReason::NonFiniteTransform),
        "{:?}",
        stats.ignored_entities
    );
    assert!(stats.shadow_maps.is_empty(), "{:?}", stats.shadow_maps);
    assert!(
        r.read_hdr()
            .unwrap()
            .pixels
            .iter()
            .flatten()
            .all(|c| c.is_finite())
    );
}

#[test]
fn over_capacity_the_lights_that_matter_most_on_screen_keep_their_shadows() {
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    r.keep_hdr(true);
    let (kind, world) = point(0.0);
    let mut scene = caster_scene(kind, world, 1.0, Vec3::ZERO);
    let LightKind::Point {
        color, intensity, ..
    } = kind
    else {
        unreachable!()
    };
    // A small light far from the camera: it matters least.
    scene.lights.push(SceneLight {
        name: "far".into(),
        kind: LightKind::Point {
            color,
            intensity,
            range: 4.0,
            radius: 0.0,
        },
        world: Mat4::from_translation(Vec3::new(-3.0, 1.5, -8.0)),
    });
    scene.lights.push(SceneLight {
        name: "near".into(),
        kind,
        world: Mat4::from_translation(Vec3::new(-2.0, 3.0, 2.0)),
    });
    let mut settings = view(ShadowFilter::Auto);
    settings.shadows.capacity = 12;
    let stats = r
        .render(&frame(&scene, settings, ShadowSettings::on(256)))
        .unwrap();
    let skipped: Vec<_> = stats
        .shadow_maps
        .iter()
        .filter(|m| {
            m.reason
                .as_deref()
                .is_some_and(|r| r.contains("over capacity"))
        })
        .collect();
    assert_eq!(skipped.len(), 1, "{:?}", stats.shadow_maps);
    assert_eq!(
        skipped[0].light, 1,
        "the far, small light loses its shadows"
    );
    assert!(
        skipped[0]
            .reason
            .as_deref()
            .unwrap()
            .contains("ranks 3 of 3")
    );
    let mapped: Vec<u32> = stats
        .shadow_maps
        .iter()
        .filter(|m| m.map != "light")
        .map(|m| m.light)
        .collect();
    assert_eq!(mapped.len(), 12);
    assert!(mapped.iter().all(|&l| l == 0 || l == 2));
}

#[test]
fn the_visibility_comparator_fails_on_wrong_visibility() {
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    r.keep_hdr(true);
    let (kind, world) = spot(0.0);
    let scene = caster_scene(kind, world, 1.0, Vec3::ZERO);
    let settings = view(ShadowFilter::Pcf);
    let g = gpu_pair(&mut r, &scene, settings, 1024);
    let truth = reference_pair(&scene, settings, hard(), 1);
    let good = compare_visibility(
        &g.shadowed,
        &g.unshadowed,
        &truth.shadowed,
        &truth.unshadowed,
        RECEIVER,
    )
    .unwrap();
    assert!(good.mismatch_fraction() <= 0.01);
    // No shadows at all: every truly shadowed receiver leaks.
    let lit = compare_visibility(
        &g.unshadowed,
        &g.unshadowed,
        &truth.shadowed,
        &truth.unshadowed,
        RECEIVER,
    )
    .unwrap();
    assert_eq!(lit.leaks, lit.shadowed_in_truth);
    assert!(lit.mismatch_fraction() > 0.01, "{lit:?}");
    // Shadows moved by 6 pixels: acne and leaks both.
    let mut shifted = g.shadowed.clone();
    for y in 0..H {
        for x in 0..W {
            let sx = (x + 6).min(W - 1);
            shifted.pixels[(y * W + x) as usize] = g.shadowed.pixels[(y * W + sx) as usize];
        }
    }
    let moved = compare_visibility(
        &shifted,
        &g.unshadowed,
        &truth.shadowed,
        &truth.unshadowed,
        RECEIVER,
    )
    .unwrap();
    assert!(
        moved.acne > 0 && moved.leaks > 0 && moved.mismatch_fraction() > 0.01,
        "{moved:?}"
    );
    // Everything shadowed: every truly lit receiver is acne.
    let dark = HdrImage::new(W, H);
    let acne = compare_visibility(
        &dark,
        &g.unshadowed,
        &truth.shadowed,
        &truth.unshadowed,
        RECEIVER,
    )
    .unwrap();
    assert_eq!(acne.acne, acne.receivers - acne.shadowed_in_truth);
    // NaN in the test image is a typed error, not a count.
    let mut nan = g.shadowed.clone();
    nan.pixels[5] = [f32::NAN; 3];
    assert!(matches!(
        compare_visibility(
            &nan,
            &g.unshadowed,
            &truth.shadowed,
            &truth.unshadowed,
            RECEIVER
        ),
        Err(lamplight::metrics::MetricError::NonFinite {
            image: Which::Test,
            pixels: 1
        })
    ));
}

/// The ECS path: `CastsShadows` on light entities turns the maps on and off.
#[test]
fn casts_shadows_on_light_entities_drives_the_maps() {
    use lamplight::ecs::{RenderOutput, SceneApp};
    let ctx = gpu();
    let (kind, world) = spot(0.0);
    let scene = caster_scene(kind, world, 1.0, Vec3::ZERO);
    let mut app = SceneApp::new(&scene, W, H);
    app.set_output(RenderOutput::Headless(Box::new(HeadlessRenderer::new(
        &ctx,
    ))));
    app.update();
    let off = app.last_frame().stats.clone().unwrap();
    assert_eq!(
        off.pass("shadows").unwrap().reason.as_deref(),
        Some("no light casts shadows")
    );
    app.set_shadows(Some(ShadowSettings::on(512)));
    app.update();
    let on = app.last_frame().stats.clone().unwrap();
    assert_eq!(
        on.shadow_maps_in(ShadowMapState::Rendered),
        1,
        "{:?}",
        on.shadow_maps
    );
    app.update();
    let again = app.last_frame().stats.clone().unwrap();
    assert_eq!(
        again.shadow_maps_in(ShadowMapState::Reused),
        1,
        "{:?}",
        again.shadow_maps
    );
    app.set_shadows(None);
    app.update();
    let removed = app.last_frame().stats.clone().unwrap();
    assert!(removed.shadow_maps.is_empty(), "{:?}", removed.shadow_maps);
}

/// A glTF light's extras `{"lamplight_shadows": RES}` spawn it with `CastsShadows`.
#[test]
fn shadow_flags_from_the_scene_file_reach_the_ecs_lights() {
    use lamplight::ecs::{RenderOutput, SceneApp};
    let ctx = gpu();
    let (kind, world) = spot(0.0);
    let mut scene = caster_scene(kind, world, 1.0, Vec3::ZERO);
    scene.shadow_lights = vec![(0, 512)];
    let mut app = SceneApp::new(&scene, W, H);
    app.set_output(RenderOutput::Headless(Box::new(HeadlessRenderer::new(
        &ctx,
    ))));
    app.update();
    let stats = app.last_frame().stats.clone().unwrap();
    assert_eq!(
        stats.shadow_maps_in(ShadowMapState::Rendered),
        1,
        "{:?}",
        stats.shadow_maps
    );
    assert_eq!(
        stats.shadow_maps[0].resolution, 512,
        "{:?}",
        stats.shadow_maps
    );
}

/// Cascades do not shimmer: turning the camera in place keeps every cascade's texel
/// size, and moving it shifts each map by whole texels of one world-fixed grid.
#[test]
fn cascades_are_texel_snapped_and_rotation_invariant() {
    use lamplight::render::passes::shadows::plan;
    let (kind, world) = sun(35.0);
    let scene = caster_scene(kind, world, 1.0, Vec3::ZERO);
    let base = frame(&scene, view(ShadowFilter::Auto), ShadowSettings::on(1024));
    let cascades = |f: &FrameData| plan(f, 8192, 256).maps;
    let a = cascades(&base);
    assert_eq!(a.len(), 4);
    let with_camera = |m: Mat4| {
        let mut f = base.clone();
        f.view =
            lamplight::frame::ViewData::new(m, f.view.yfov, f.view.near, W, H, f.view.settings);
        f
    };
    let cam = base.view.world_from_view;
    let turned = cascades(&with_camera(Mat4::from_rotation_y(0.3) * cam));
    let moved = cascades(&with_camera(
        Mat4::from_translation(Vec3::new(0.37, 0.0, -0.21)) * cam,
    ));
    let probe = glam::DVec3::new(0.3, 0.0, -0.4);
    let mut compared = 0;
    for k in 0..4 {
        // Same far plane when turning in place: the same split spheres.
        let (ta, tt) = (a[k].gpu.params[2], turned[k].gpu.params[2]);
        assert!(
            (ta - tt).abs() <= 1e-6 * ta,
            "cascade {k}: texel {ta} vs {tt} after turning"
        );
        let ndc = |m: &lamplight::render::passes::shadows::PlannedMap| {
            let c = m.clip_from_world * probe.extend(1.0);
            glam::DVec2::new(c.x, c.y) * 0.5 * m.resolution as f64
        };
        if a[k].gpu.params[2] == moved[k].gpu.params[2] {
            let shift = ndc(&a[k]) - ndc(&moved[k]);
            let frac = (shift - shift.round()).abs();
            assert!(
                frac.max_element() < 1e-3,
                "cascade {k}: moved by {shift} texels"
            );
            compared += 1;
        }
    }
    assert!(compared >= 2, "the move changed most cascades' size");
}
