//! Light units, exposure and tonemaps on the real driver: KHR_lights_punctual's
//! candela over a white Lambertian plane, every tonemap against its CPU mirror over a
//! ramp of HDR values, and auto exposure against its CPU formula.

mod common;

use common::*;
use glam::{Mat4, Vec3};
use lamplight::frame::{Exposure, FrameData, Tonemap, ViewSettings, ev100_to_multiplier};
use lamplight::render::HeadlessRenderer;
use lamplight::scene::{LightKind, Material};
use lamplight::shading::display_rgb8_with;
use std::f32::consts::PI;

const W: u32 = 160;
const H: u32 = 120;

fn white() -> Material {
    Material {
        name: "white".into(),
        base_color: [1.0, 1.0, 1.0, 1.0],
        metallic: 0.0,
        roughness: 1.0,
        ..Default::default()
    }
}

fn point(intensity: f32, height: f32) -> (LightKind, Mat4) {
    (
        LightKind::Point {
            color: Vec3::ONE,
            intensity,
            // Far beyond the plane point, so the range window is 1 there.
            range: 1000.0,
            radius: 0.0,
        },
        Mat4::from_translation(Vec3::new(0.0, height, 0.0)),
    )
}

/// The pixel whose centre sees the plane closest to `p`.
fn pixel_at(frame: &FrameData, p: Vec3) -> usize {
    let mut best = (f32::INFINITY, 0);
    for y in 0..H {
        for x in 0..W {
            let (o, d) = pixel_ray(frame, x, y);
            let hit = o + d * (-o.y / d.y);
            let e = hit.distance(p);
            if e < best.0 {
                best = (e, (y * W + x) as usize);
            }
        }
    }
    best.1
}

/// HDR radiance (no ambient, no exposure) of the plane point under a point light of
/// `intensity` cd at `height` m.
fn radiance_under(intensity: f32, height: f32) -> f32 {
    let (light, world) = point(intensity, height);
    let scene = plane_scene(white(), light, world);
    let settings = ViewSettings {
        ambient: Vec3::ZERO,
        ..settings()
    };
    let frame = FrameData::from_scene(&scene, W, H, settings);
    let mut r = HeadlessRenderer::new(&gpu());
    r.keep_hdr(true);
    r.render(&frame).unwrap();
    let hdr = r.read_hdr().unwrap();
    hdr.pixels[pixel_at(&frame, Vec3::ZERO)][1]
}

#[test]
fn point_light_candela_over_white_lambertian_plane_is_i_over_d2_pi() {
    // KHR_lights_punctual: a point light of I cd gives illuminance I/d² at distance d
    // head-on; a white Lambertian surface reflects E/π nits. lamplight's dielectric
    // BRDF (F0 0.04, roughness 1) is within [0.96, 1.10] of Lambert head-on
    // (`shading::tests::white_lambert_reflects_irradiance_over_pi`).
    for (i, d) in [(30.0, 1.5), (30.0, 3.0), (200.0, 4.0)] {
        let got = radiance_under(i, d);
        let lambert = i / (d * d) / PI;
        let ratio = got / lambert;
        eprintln!("I {i} cd at {d} m: {got} nits, Lambert {lambert}, ratio {ratio:.4}");
        assert!(
            (0.94..1.12).contains(&ratio),
            "{i} cd at {d} m: {got} nits, expected about {lambert} (I/d²/π)"
        );
    }
    // Inverse square: twice the distance, a quarter of the radiance.
    let (near, far) = (radiance_under(30.0, 1.5), radiance_under(30.0, 3.0));
    assert!(((near / far) / 4.0 - 1.0).abs() < 0.03, "{near} / {far}");
}

/// A plane under a strong point light, seen obliquely: exposed radiance from far
/// below 0.01 up to several hundred, a ramp through every tonemap's range.
fn ramp_scene() -> lamplight::scene::Scene {
    let (light, world) = point(400.0, 0.6);
    plane_scene(white(), light, world)
}

#[test]
fn every_tonemap_matches_its_cpu_mirror_over_an_hdr_ramp() {
    let ctx = gpu();
    let scene = ramp_scene();
    for tonemap in Tonemap::ALL {
        let settings = ViewSettings {
            exposure: Exposure::Manual(1.0),
            tonemap,
            ambient: Vec3::ZERO,
            ..settings()
        };
        let frame = FrameData::from_scene(&scene, W, H, settings);
        let mut r = HeadlessRenderer::new(&ctx);
        // The tonemap pass (HDR kept and read back as its input) ...
        r.keep_hdr(true);
        let stats = r.render(&frame).unwrap();
        assert!(stats.pass("tonemap").unwrap().ran);
        assert_eq!(stats.tonemap, tonemap.name());
        let hdr = r.read_hdr().unwrap();
        let via_pass = r.read_image().unwrap();
        // ... and the lighting pass tonemapping into the output itself.
        r.keep_hdr(false);
        let stats = r.render(&frame).unwrap();
        assert!(!stats.pass("tonemap").unwrap().ran, "fused");
        let fused = r.read_image().unwrap();
        save_image(&format!("tonemap_ramp_{}", tonemap.name()), &via_pass);
        let lum: Vec<f32> = hdr
            .pixels
            .iter()
            .map(|p| lamplight::frame::luminance(Vec3::from(*p)))
            .collect();
        let (lo, hi) = lum
            .iter()
            .fold((f32::INFINITY, 0f32), |(a, b), &l| (a.min(l), b.max(l)));
        assert!(lo < 0.05 && hi > 20.0, "the ramp spans {lo}..{hi}");
        let (mut worst_pass, mut worst_fused) = (0i32, 0i32);
        for (i, p) in hdr.pixels.iter().enumerate() {
            let want = display_rgb8_with(Vec3::from(*p), 1.0, tonemap);
            for k in 0..3 {
                let w = want[k] as i32;
                worst_pass = worst_pass.max((w - via_pass.as_raw()[i * 4 + k] as i32).abs());
                worst_fused = worst_fused.max((w - fused.as_raw()[i * 4 + k] as i32).abs());
            }
        }
        eprintln!(
            "{}: HDR {lo:.4}..{hi:.1}, worst 8-bit difference {worst_pass} (tonemap pass), {worst_fused} (fused)",
            tonemap.name()
        );
        assert!(
            worst_pass <= 1,
            "{tonemap:?}: tonemap pass off by {worst_pass}/255"
        );
        // The fused path shades in f32 and rounds like f16 storage; one step more.
        assert!(
            worst_fused <= 2,
            "{tonemap:?}: fused output off by {worst_fused}/255"
        );
    }
}

#[test]
fn auto_exposure_meters_like_the_cpu_formula_and_holds_still_frames() {
    let ctx = gpu();
    let scene = ramp_scene();
    let settings = ViewSettings {
        exposure: Exposure::AUTO,
        ..settings()
    };
    let frame = FrameData::from_scene(&scene, W, H, settings);
    let mut r = HeadlessRenderer::new(&ctx);
    r.keep_hdr(true);
    let first = r.render(&frame).unwrap();
    assert!(first.pass("auto_exposure").unwrap().ran);
    assert_eq!(first.exposure.mode, "auto");
    let hdr = r.read_hdr().unwrap();
    let img = r.read_image().unwrap();
    let cpu = lamplight::frame::AutoExposure::DEFAULT.meter(&hdr);
    let gpu = first.exposure.ev100.expect("read back");
    eprintln!("auto exposure: GPU EV100 {gpu}, CPU {cpu}");
    assert!((gpu - cpu).abs() < 0.02, "GPU {gpu} vs CPU {cpu}");
    // The first frame is exposed with its own metering.
    let m = ev100_to_multiplier(gpu);
    let mut worst = 0i32;
    for (i, p) in hdr.pixels.iter().enumerate() {
        let want = display_rgb8_with(Vec3::from(*p), m, Tonemap::Aces);
        for k in 0..3 {
            worst = worst.max((want[k] as i32 - img.as_raw()[i * 4 + k] as i32).abs());
        }
    }
    assert!(worst <= 1, "auto-exposed image off by {worst}/255");
    // A still scene stays where it converged.
    for _ in 0..3 {
        let s = r.render(&frame).unwrap();
        let ev = s.exposure.ev100.unwrap();
        assert!((ev - gpu).abs() < 1e-3, "{ev} drifted from {gpu}");
    }
    // Twice the light: one EV up, reached gradually (adaptation) from the old value.
    let mut brighter = scene.clone();
    if let LightKind::Point { intensity, .. } = &mut brighter.lights[0].kind {
        *intensity *= 2.0;
    }
    let frame2 = FrameData::from_scene(&brighter, W, H, settings);
    let s = r.render(&frame2).unwrap();
    let ev = s.exposure.ev100.unwrap();
    assert!(ev > gpu && ev < gpu + 1.0, "adapting: {gpu} -> {ev}");
    // A fixed exposure skips the pass and reports its EV100.
    let fixed = FrameData::from_scene(
        &scene,
        W,
        H,
        ViewSettings {
            exposure: Exposure::Ev100(3.0),
            ..settings
        },
    );
    let s = r.render(&fixed).unwrap();
    let pass = s.pass("auto_exposure").unwrap();
    assert!(!pass.ran && pass.reason.as_deref().unwrap().contains("EV100 3"));
    assert_eq!(s.exposure.ev100, Some(3.0));
    assert!((s.exposure.multiplier.unwrap() - 1.0 / (1.2 * 8.0)).abs() < 1e-6);
}

#[test]
fn the_default_camera_frames_every_corner_for_any_aspect() {
    use lamplight::frame::ViewData;
    use lamplight::math::Aabb;
    use lamplight::scene::SceneCamera;
    let boxes = [
        Aabb {
            min: Vec3::new(-32.0, 0.0, -32.0),
            max: Vec3::new(32.0, 3.0, 32.0),
        },
        Aabb {
            min: Vec3::new(0.0, 0.0, 0.0),
            max: Vec3::new(0.556, 0.549, 0.56),
        },
        Aabb {
            min: Vec3::new(-1.0, -20.0, 4.0),
            max: Vec3::new(1.0, 20.0, 5.0),
        },
    ];
    for b in boxes {
        for (w, h) in [(1280u32, 720u32), (720, 1280), (512, 512), (1800, 600)] {
            let aspect = w as f32 / h as f32;
            let cam = SceneCamera::framing(&b, aspect);
            let view = ViewData::from_camera(&cam, w, h, ViewSettings::default());
            let m = view.clip_from_world();
            let mut widest = 0f32;
            for i in 0..8 {
                let pick = |bit: u32, lo: f32, hi: f32| if i & bit == 0 { lo } else { hi };
                let c = Vec3::new(
                    pick(1, b.min.x, b.max.x),
                    pick(2, b.min.y, b.max.y),
                    pick(4, b.min.z, b.max.z),
                );
                let depth = -(view.view_from_world.transform_point3(c).z);
                let clip = m * c.extend(1.0);
                let ndc = clip.truncate() / clip.w;
                assert!(
                    depth > cam.znear && ndc.x.abs() <= 1.0 && ndc.y.abs() <= 1.0,
                    "{b:?} at {w}x{h}: corner {c} at {ndc} (depth {depth}, near {})",
                    cam.znear
                );
                widest = widest.max(ndc.x.abs()).max(ndc.y.abs());
            }
            // Tight: the box is not a speck in the middle.
            assert!(widest > 0.85, "{b:?} at {w}x{h}: widest corner at {widest}");
            // Looking down from above and in front.
            let eye = view.position();
            assert!(eye.y > b.center().y && eye.z > b.center().z && eye.x > b.center().x);
        }
    }
}

#[test]
fn the_default_rig_lights_only_scenes_without_light_sources() {
    let (light, world) = point(10.0, 1.0);
    let mut lit = plane_scene(white(), light, world);
    assert!(!lit.add_default_lights(), "a punctual light");
    lit.lights.clear();
    assert!(lit.add_default_lights());
    assert!(matches!(
        lit.lights[0].kind,
        LightKind::Directional { illuminance, .. } if illuminance == lamplight::scene::DEFAULT_KEY_ILLUMINANCE
    ));
    let mut glowing = plane_scene(
        Material {
            emissive: [1.0, 1.0, 1.0],
            ..white()
        },
        light,
        world,
    );
    glowing.lights.clear();
    assert!(!glowing.add_default_lights(), "an emissive surface");
}
