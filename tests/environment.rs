//! Environment lighting on the GPU (issue #19): the furnace test (white spheres of every
//! roughness under a uniform white environment return it), its comparator failing on
//! uncompensated and wrong environments, the sky, bad input, and frames without an
//! environment building none of its code.

mod common;

use common::*;
use glam::{Mat4, Vec3};
use lamplight::environment::{Environment, EnvironmentError};
use lamplight::frame::{Exposure, FrameData, ViewSettings};
use lamplight::hdr::HdrImage;
use lamplight::render::HeadlessRenderer;
use lamplight::scene::{Material, Scene};
use std::path::Path;
use std::sync::Arc;

const W: u32 = 384;
const H: u32 = 160;
/// The spheres' perceptual roughness, left to right.
const ROUGHNESS: [f32; 6] = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0];
/// How far the furnace may be from the environment (issue #19: 2 %).
const FURNACE_TOLERANCE: f32 = 0.02;

fn centre(row: usize, i: usize) -> Vec3 {
    Vec3::new(-5.0 + 2.0 * i as f32, 1.1 - 2.2 * row as f32, 0.0)
}

/// Two rows of unit spheres, white metal above and white dielectric below, roughness
/// rising left to right, no lights.
fn furnace_scene() -> Scene {
    let mut scene = Scene::default();
    for (row, metallic) in [1.0f32, 0.0].into_iter().enumerate() {
        for (i, &roughness) in ROUGHNESS.iter().enumerate() {
            let m = Material {
                base_color: [1.0, 1.0, 1.0, 1.0],
                metallic,
                roughness,
                ..Material::default()
            };
            add(
                &mut scene,
                sphere(48, 96),
                m,
                Mat4::from_translation(centre(row, i)),
            );
        }
    }
    scene.cameras.push(camera_looking_at(
        Vec3::new(0.0, 0.0, 14.0),
        Vec3::ZERO,
        22.0,
    ));
    scene
}

fn frame(scene: &Scene, env: Option<Environment>) -> FrameData {
    let settings = ViewSettings {
        exposure: Exposure::Manual(1.0),
        ..ViewSettings::default()
    };
    FrameData::from_scene(scene, W, H, settings).with_environment(env.map(Arc::new))
}

fn render(r: &mut HeadlessRenderer, frame: &FrameData, name: &str) -> HdrImage {
    r.keep_hdr(true);
    let stats = r.render(frame).unwrap();
    assert!(stats.environment.enabled == frame.environment.is_some());
    save_image(name, &r.read_image().unwrap());
    let hdr = r.read_hdr().unwrap();
    assert!(
        hdr.pixels.iter().flatten().all(|c| c.is_finite()),
        "{name}: a non-finite pixel"
    );
    hdr
}

/// Mean radiance over the inner 80 % (by radius) of each sphere's disc, [row][sphere].
fn sphere_means(frame: &FrameData, hdr: &HdrImage) -> [[Vec3; 6]; 2] {
    let mut sum = [[Vec3::ZERO; 6]; 2];
    let mut n = [[0u32; 6]; 2];
    for y in 0..H {
        for x in 0..W {
            let (o, d) = pixel_ray(frame, x, y);
            for row in 0..2 {
                for i in 0..6 {
                    let c = centre(row, i);
                    let t = (c - o).dot(d);
                    let miss = (o + d * t - c).length();
                    if miss < 0.8 {
                        sum[row][i] += hdr.get(x, y);
                        n[row][i] += 1;
                    }
                }
            }
        }
    }
    std::array::from_fn(|row| {
        std::array::from_fn(|i| {
            assert!(
                n[row][i] > 50,
                "sphere {row},{i} covers {} pixels",
                n[row][i]
            );
            sum[row][i] / n[row][i] as f32
        })
    })
}

/// The furnace comparator: the largest relative deviation of any sphere's mean from
/// `expected`.
fn furnace_error(means: &[[Vec3; 6]; 2], expected: f32) -> f32 {
    means
        .iter()
        .flatten()
        .map(|m| ((*m - Vec3::splat(expected)).abs() / expected).max_element())
        .fold(0.0, f32::max)
}

#[test]
fn furnace_white_spheres_return_the_environment_and_the_comparator_fails_without_compensation() {
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let scene = furnace_scene();
    let radiance = 1.0;
    let on = frame(
        &scene,
        Some(Environment::uniform(Vec3::splat(radiance), 1.0)),
    );
    let hdr = render(&mut r, &on, "environment_furnace");
    let means = sphere_means(&on, &hdr);
    eprintln!("furnace, compensation on: {means:?}");
    let err = furnace_error(&means, radiance);
    assert!(
        err <= FURNACE_TOLERANCE,
        "furnace error {err} > {FURNACE_TOLERANCE}"
    );
    // The sky is the environment too.
    let corner = hdr.get(2, 2);
    assert!(
        (corner - Vec3::splat(radiance)).abs().max_element() < 0.01,
        "{corner}"
    );

    // Without compensation the rough metals lose energy the comparator sees.
    let off = frame(
        &scene,
        Some(Environment::uniform(Vec3::splat(radiance), 1.0).with_compensation(false)),
    );
    let hdr = render(&mut r, &off, "environment_furnace_uncompensated");
    let loss = sphere_means(&off, &hdr);
    eprintln!("furnace, compensation off: {loss:?}");
    let rough_metal = loss[0][5].x;
    assert!(
        rough_metal < radiance * 0.9,
        "uncompensated rough metal {rough_metal}: no multiple-scattering loss?"
    );
    assert!(furnace_error(&loss, radiance) > FURNACE_TOLERANCE);
    // The mirror loses (almost) nothing either way.
    assert!((loss[0][0].x - radiance).abs() < FURNACE_TOLERANCE);

    // A wrong environment (intensity 0.9 where 1 was expected) fails the comparator.
    let wrong = frame(
        &scene,
        Some(Environment::uniform(Vec3::splat(radiance), 0.9)),
    );
    let hdr = render(&mut r, &wrong, "environment_furnace_wrong");
    assert!(furnace_error(&sphere_means(&wrong, &hdr), radiance) > FURNACE_TOLERANCE);
}

#[test]
fn environment_lights_metals_and_frames_without_one_build_no_environment_code() {
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let scene = furnace_scene();
    let plain = frame(&scene, None);
    r.keep_hdr(true);
    let stats = r.render(&plain).unwrap();
    assert!(!stats.environment.enabled);
    assert!(
        stats
            .environment
            .reason
            .as_deref()
            .is_some_and(|r| r.contains("no environment")),
        "{:?}",
        stats.environment
    );
    assert!(
        !stats
            .shader_specialisations
            .iter()
            .any(|s| s.contains("ENVIRONMENT"))
    );
    let hdr = r.read_hdr().unwrap();
    // Without lights or environment a white mirror metal gets no ambient at all.
    let means = sphere_means(&plain, &hdr);
    assert!(means[0][0].max_element() < 0.01, "{:?}", means[0][0]);

    let env_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/env/sky.hdr");
    let env = Environment::load(&env_path, 1.0).unwrap();
    let lit = frame(&scene, Some(env));
    let stats = r.render(&lit).unwrap();
    let e = &stats.environment;
    assert!(
        e.enabled && e.prefilter_ms.is_some_and(|ms| ms > 0.0),
        "{e:?}"
    );
    assert_eq!(e.source_size, Some([256, 128]));
    save_image("environment_sky_spheres", &r.read_image().unwrap());
    let hdr = r.read_hdr().unwrap();
    let means = sphere_means(&lit, &hdr);
    for m in means.iter().flatten() {
        assert!(
            m.min_element() > 0.05,
            "a sphere stays dark under the sky: {m}"
        );
    }
    let second = r.render(&lit).unwrap();
    assert!(
        !second.environment.prefiltered_this_frame,
        "prefiltered twice"
    );
}

fn write(path: &Path, bytes: &[u8]) {
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn bad_environment_files_are_typed_errors() {
    let dir = std::env::temp_dir().join(format!("lamplight-env-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let missing = dir.join("missing.hdr");
    assert!(matches!(
        Environment::load(&missing, 1.0),
        Err(EnvironmentError::Read { .. })
    ));
    let garbage = dir.join("garbage.hdr");
    write(&garbage, b"#?RADIANCE\nnot really\n");
    let e = Environment::load(&garbage, 1.0).unwrap_err();
    assert!(matches!(e, EnvironmentError::Read { .. }), "{e}");
    let png = dir.join("sky.png");
    write(&png, b"x");
    assert!(matches!(
        Environment::load(&png, 1.0),
        Err(EnvironmentError::UnsupportedType { .. })
    ));
    // A square EXR is not an equirect.
    let square = dir.join("square.exr");
    HdrImage::new(8, 8).save_exr(&square).unwrap();
    let e = Environment::load(&square, 1.0).unwrap_err();
    assert!(
        matches!(
            e,
            EnvironmentError::NotEquirect {
                width: 8,
                height: 8,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("twice as wide"), "{e}");
    let ok = dir.join("ok.exr");
    HdrImage::new(8, 4).save_exr(&ok).unwrap();
    assert!(matches!(
        Environment::load(&ok, f32::NAN),
        Err(EnvironmentError::BadIntensity(_))
    ));
    // NaN and infinite texels are clamped with a warning, and never reach a pixel.
    let mut poisoned = HdrImage::new(16, 8);
    for (i, p) in poisoned.pixels.iter_mut().enumerate() {
        *p = match i % 3 {
            0 => [f32::NAN, 1.0, 1.0],
            1 => [f32::INFINITY, 1.0, 1.0],
            _ => [1.0, 1.0, 1.0],
        };
    }
    let nan = dir.join("nan.exr");
    poisoned.save_exr(&nan).unwrap();
    let env = Environment::load(&nan, 1.0).unwrap();
    assert!(env.clamped_texels > 0 && !env.warnings().is_empty());
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let f = frame(&furnace_scene(), Some(env));
    let hdr = render(&mut r, &f, "environment_clamped");
    assert!(hdr.pixels.iter().flatten().all(|c| c.is_finite()));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The reference samples the same environment (escaping rays, the diffuse term along
/// cosine-sampled directions, the specular along GGX-sampled ones), so without the
/// GPU's multiple-scattering compensation (which the reference's single-scattering BRDF
/// lacks) each sphere's mean agrees; a wrong environment does not.
#[test]
fn reference_sees_the_same_environment() {
    let env_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/env/sky.hdr");
    let env = || {
        Environment::load(&env_path, 1.0)
            .unwrap()
            .with_compensation(false)
    };
    let scene = furnace_scene();
    let f = frame(&scene, Some(env()));
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let gpu_means = sphere_means(&f, &render(&mut r, &f, "environment_gpu_vs_reference"));
    let settings = lamplight::reference::ReferenceSettings {
        spp: 16,
        ..Default::default()
    };
    let truth = lamplight::reference::render_reference(&f, &settings, false).unwrap();
    save_image("environment_reference", &truth.to_display(1.0));
    let truth_means = sphere_means(&f, &truth);
    let worst = |a: &[[Vec3; 6]; 2], b: &[[Vec3; 6]; 2]| {
        a.iter()
            .flatten()
            .zip(b.iter().flatten())
            .map(|(a, b)| ((*a - *b).abs() / b.max(Vec3::splat(1e-3))).max_element())
            .fold(0.0f32, f32::max)
    };
    let err = worst(&gpu_means, &truth_means);
    eprintln!("GPU {gpu_means:?}\nreference {truth_means:?}\nworst relative difference {err}");
    assert!(err < 0.07, "GPU and reference disagree by {err}");
    // The sky itself matches too.
    let (a, b) = (
        hdr_corner(&render(&mut r, &f, "environment_gpu_sky")),
        hdr_corner(&truth),
    );
    assert!(((a - b).abs() / b).max_element() < 0.03, "{a} {b}");
    // The same reference against a GPU frame under a 20 % dimmer sky fails.
    let dim = frame(
        &scene,
        Some(
            Environment::load(&env_path, 0.8)
                .unwrap()
                .with_compensation(false),
        ),
    );
    let dim_means = sphere_means(&dim, &render(&mut r, &dim, "environment_gpu_dim"));
    assert!(worst(&dim_means, &truth_means) > 0.07);
}

fn hdr_corner(img: &HdrImage) -> Vec3 {
    (0..8)
        .flat_map(|y| (0..8).map(move |x| (x, y)))
        .map(|(x, y)| img.get(x, y))
        .sum::<Vec3>()
        / 64.0
}
