//! One light over a plane on the real driver, compared per pixel with radiance
//! predicted in Rust from the same BRDF (`lamplight::shading`).

mod common;

use common::*;
use glam::{Mat4, Vec3};
use lamplight::frame::FrameData;
use lamplight::render::HeadlessRenderer;
use lamplight::render::readback::read_rgba16f;
use lamplight::scene::{LightKind, Material};
use lamplight::shading::{Surface, display_rgb8, light_incidence, linear_to_srgb, srgb_to_linear};

const W: u32 = 160;
const H: u32 = 120;
/// f16 storage (2^-11 relative) and depth reconstruction, plus the 11-bit octahedral
/// normal (≤ 0.12°), which moves a roughness-0.35 highlight by up to ~0.5 %. Albedo
/// quantisation is modelled in the prediction.
const REL_TOL: f32 = 0.006;
const ABS_TOL: f32 = 2e-3;

fn material() -> Material {
    Material {
        name: "grey".into(),
        base_color: [0.7, 0.6, 0.5, 1.0],
        metallic: 0.0,
        roughness: 0.35,
        ..Default::default()
    }
}

/// The material as the G-buffer stores it: roughness and metallic in 8 bits.
fn stored_material(m: &Material) -> Material {
    Material {
        roughness: lamplight::render::gbuffer::unorm8(m.roughness),
        metallic: lamplight::render::gbuffer::unorm8(m.metallic),
        ..m.clone()
    }
}

/// The G-buffer stores albedo as 8-bit sRGB; drivers may round or truncate, so
/// predictions are made for the 8-bit code below (`step = 0`) and above (`step = 1`).
fn stored_albedo(mat: &Material, step: f32) -> Vec3 {
    Vec3::from(
        Vec3::from_slice(&mat.base_color[..3])
            .to_array()
            .map(|c| srgb_to_linear(((linear_to_srgb(c) * 255.0).floor() + step) / 255.0)),
    )
}

fn expected_radiance(
    frame: &FrameData,
    mat: &Material,
    albedo: Vec3,
    intensity_scale: f32,
) -> Vec<[f32; 3]> {
    let base = albedo;
    let mut out = Vec::new();
    for y in 0..H {
        for x in 0..W {
            let (o, d) = pixel_ray(frame, x, y);
            let t = -o.y / d.y;
            let p = o + d * t;
            let s = Surface::new(base, mat.metallic, mat.roughness, Vec3::Y, -d);
            let mut c = s.diffuse_color * frame.view.settings.ambient;
            for l in frame.lights.iter() {
                let (dir, e) = light_incidence(l, p);
                c += s.brdf_cos(dir) * e * intensity_scale;
            }
            out.push(c.to_array());
        }
    }
    out
}

fn render(light: LightKind, light_world: Mat4) -> (FrameData, Vec<[f32; 3]>, image::RgbaImage) {
    let ctx = gpu();
    let scene = plane_scene(material(), light, light_world);
    let frame = FrameData::from_scene(&scene, W, H, settings());
    let mut r = HeadlessRenderer::new(&ctx);
    // The radiance from a frame that keeps HDR; the 8-bit image from a default frame,
    // whose lighting pass tonemaps into the output itself.
    r.keep_hdr(true);
    r.render(&frame).unwrap();
    assert!(r.renderer.hdr_kept());
    let hdr = read_rgba16f(&ctx, &r.renderer.targets().unwrap().hdr().texture).unwrap();
    r.keep_hdr(false);
    let stats = r.render(&frame).unwrap();
    assert!(
        stats.pass("tonemap").is_some_and(|p| !p.ran),
        "a default deferred frame tonemaps in its lighting pass"
    );
    let img = r.read_image().unwrap();
    (frame, hdr.iter().map(|p| [p[0], p[1], p[2]]).collect(), img)
}

fn check(light: LightKind, light_world: Mat4) {
    let (frame, gpu, img) = render(light, light_world);
    save_image(&format!("analytic_{}", light_name(&light)), &img);
    let m = stored_material(&material());
    let expected = expected_radiance(&frame, &m, Vec3::from_slice(&m.base_color[..3]), 1.0);
    let (lo, hi) = (
        expected_radiance(&frame, &m, stored_albedo(&m, 0.0), 1.0),
        expected_radiance(&frame, &m, stored_albedo(&m, 1.0), 1.0),
    );
    let lit = expected.iter().filter(|e| e[0] > 0.1).count();
    assert!(
        lit > (W * H / 10) as usize,
        "the light must visibly light the plane ({lit} pixels lit)"
    );
    let c = compare_bracket(&gpu, &lo, &hi, REL_TOL, ABS_TOL);
    eprintln!(
        "{light:?}: max abs {:.2e}, max rel {:.2e}",
        c.max_abs, c.max_rel
    );
    assert_eq!(c.failures, 0, "{c:?}");

    // The tonemapped 8-bit output matches the CPU tonemap of the expected radiance.
    let mut worst = 0i32;
    for (i, e) in expected.iter().enumerate() {
        let want = display_rgb8(
            Vec3::from(*e),
            frame.view.settings.exposure.fixed_multiplier().unwrap(),
        );
        let got = img.as_raw()[i * 4..i * 4 + 3].to_vec();
        for k in 0..3 {
            worst = worst.max((want[k] as i32 - got[k] as i32).abs());
        }
    }
    assert!(
        worst <= 2,
        "8-bit output differs from the CPU tonemap by {worst}/255"
    );

    // The comparator is not vacuous: the same light 10% brighter must fail.
    let (wrong_lo, wrong_hi) = (
        expected_radiance(&frame, &m, stored_albedo(&m, 0.0), 1.1),
        expected_radiance(&frame, &m, stored_albedo(&m, 1.0), 1.1),
    );
    assert!(
        compare_bracket(&gpu, &wrong_lo, &wrong_hi, REL_TOL, ABS_TOL).failures > lit / 2,
        "comparator accepted a 10% brighter image"
    );
}

fn light_name(l: &LightKind) -> &'static str {
    match l {
        LightKind::Point { .. } => "point",
        LightKind::Spot { .. } => "spot",
        LightKind::Directional { .. } => "directional",
    }
}

#[test]
fn point_light_over_plane_matches_cpu_brdf() {
    check(
        LightKind::Point {
            color: Vec3::new(1.0, 0.9, 0.8),
            intensity: 30.0,
            range: 6.0,
            radius: 0.0,
        },
        Mat4::from_translation(Vec3::new(0.5, 1.5, 0.3)),
    );
}

#[test]
fn spot_light_over_plane_matches_cpu_brdf() {
    let world =
        Mat4::look_at_rh(Vec3::new(-1.0, 2.5, 0.0), Vec3::new(0.5, 0.0, 0.5), Vec3::Y).inverse();
    check(
        LightKind::Spot {
            color: Vec3::new(0.9, 1.0, 0.7),
            intensity: 60.0,
            range: 8.0,
            inner_angle: 0.3,
            outer_angle: 0.6,
            radius: 0.0,
        },
        world,
    );
}

#[test]
fn directional_light_over_plane_matches_cpu_brdf() {
    let world = Mat4::look_at_rh(Vec3::ZERO, Vec3::new(0.3, -1.0, -0.4), Vec3::Y).inverse();
    check(
        LightKind::Directional {
            color: Vec3::new(1.0, 0.95, 0.9),
            illuminance: 2.0,
        },
        world,
    );
}

#[test]
fn light_reaches_exactly_zero_at_range() {
    let (frame, gpu, _) = render(
        LightKind::Point {
            color: Vec3::ONE,
            intensity: 30.0,
            range: 3.0,
            radius: 0.0,
        },
        Mat4::from_translation(Vec3::new(0.0, 1.0, 0.0)),
    );
    let m = material();
    let ambient_only = expected_radiance(&frame, &m, stored_albedo(&m, 1.0), 0.0);
    let light = frame.lights[0];
    let (mut outside, mut inside) = (0, 0);
    for y in 0..H {
        for x in 0..W {
            let (o, d) = pixel_ray(&frame, x, y);
            let p = o + d * (-o.y / d.y);
            let i = (y * W + x) as usize;
            if p.distance(light.position) > light.range * 1.01 {
                outside += 1;
                assert!(
                    (gpu[i][0] - ambient_only[i][0]).abs() <= 1e-3,
                    "light leaks beyond its range at pixel {x},{y}"
                );
            } else if p.distance(light.position) < light.range * 0.9 {
                inside += 1;
            }
        }
    }
    assert!(
        outside > 100 && inside > 100,
        "test must see both sides of the range ({outside} outside, {inside} inside)"
    );
}
