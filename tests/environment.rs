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
use lamplight::ktx2::{self, Cube, CubeFormat, Ktx2Error};
use lamplight::reference::{Effects, ReferenceSettings, render_reference};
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
    for y in 0..frame.view.height {
        for x in 0..frame.view.width {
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

fn sky_path() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/env/sky.hdr")
}

fn scratch_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("lamplight-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// How far (FLIP mean) a frame under a KTX2 cube of `sky.hdr` may be from the frame
/// under the `.hdr` itself: the cube (128² faces, twice the equirect's density, as
/// `env-to-ktx2` makes by default) is resampled back to a 512x256 equirect, two
/// bilinear resamplings plus the format's quantisation, which soften the horizon.
const KTX2_FLIP: f64 = 0.02;

/// KTX2 input (issue #19): `sky.hdr` converted to a cube of each format (RGB9E5 without
/// mips, RGBA16F with its mip chain) renders like the `.hdr`; a cube with its up and
/// down faces swapped does not.
#[test]
fn ktx2_cube_maps_render_like_the_equirect_they_came_from() {
    let dir = scratch_dir("ktx2");
    let hdr = Environment::load(&sky_path(), 1.0).unwrap();
    let cube = Cube::from_environment(&hdr, 128);
    let scene = furnace_scene();
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let base = render(&mut r, &frame(&scene, Some(hdr)), "environment_ktx2_hdr");
    let mut swapped = cube.clone();
    swapped.faces.swap(2, 3);
    let cases = [
        ("rgb9e5", CubeFormat::Rgb9e5, false, &cube, true),
        ("rgba16f_mips", CubeFormat::Rgba16f, true, &cube, true),
        ("swapped_faces", CubeFormat::Rgba16f, false, &swapped, false),
    ];
    for (name, format, mips, cube, should_match) in cases {
        let path = dir.join(format!("sky_{name}.ktx2"));
        write(&path, &ktx2::encode(cube, format, mips));
        let (_, levels, parsed_format) = ktx2::parse(&std::fs::read(&path).unwrap()).unwrap();
        assert_eq!(parsed_format, format);
        assert_eq!(levels, if mips { 8 } else { 1 });
        let env = Environment::load(&path, 1.0).unwrap();
        assert_eq!((env.width, env.height), (512, 256));
        let img = render(
            &mut r,
            &frame(&scene, Some(env)),
            &format!("environment_ktx2_{name}"),
        );
        let flip = lamplight::metrics::flip(&img, &base, 1.0).unwrap().mean;
        eprintln!("KTX2 {name}: FLIP mean {flip:.5} against the .hdr");
        assert_eq!(flip <= KTX2_FLIP, should_match, "{name}: FLIP {flip}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Bad KTX2 input: every problem a typed error naming it (and the file), never a
/// panic; truncations at every part of the file and random corruptions included.
#[test]
fn bad_ktx2_files_are_typed_errors_naming_the_problem() {
    let cube = Cube {
        size: 4,
        faces: std::array::from_fn(|f| vec![[f as f32, 1.0, 0.5]; 16]),
    };
    let good = ktx2::encode(&cube, CubeFormat::Rgb9e5, true);
    let env = Environment::from_ktx2("good.ktx2".into(), &good, 1.0).unwrap();
    assert_eq!((env.width, env.height), (16, 8));
    let err = |bytes: &[u8]| Environment::from_ktx2("t.ktx2".into(), bytes, 1.0).unwrap_err();
    let ktx = |bytes: &[u8]| match err(bytes) {
        EnvironmentError::Ktx2 { source, .. } => source,
        other => panic!("not a KTX2 error: {other}"),
    };
    for n in [0, 5, 11, 12, 40, 79, 80, 100, 150, good.len() - 1] {
        match ktx(&good[..n]) {
            Ktx2Error::BadMagic if n < 12 => {}
            Ktx2Error::Truncated { .. } if n >= 12 => {}
            e => panic!("cut at {n}: {e}"),
        }
    }
    let set = |at: usize, v: u32| {
        let mut b = good.clone();
        b[at..at + 4].copy_from_slice(&v.to_le_bytes());
        b
    };
    let mut magic = good.clone();
    magic[1] = b'X';
    assert_eq!(ktx(&magic), Ktx2Error::BadMagic);
    assert_eq!(ktx(&set(12, 37)), Ktx2Error::UnsupportedFormat(37));
    assert_eq!(ktx(&set(36, 1)), Ktx2Error::NotCube(1));
    assert_eq!(
        ktx(&set(24, 2)),
        Ktx2Error::NotSquare {
            width: 4,
            height: 2
        }
    );
    let mut huge = set(20, 1 << 30);
    huge[24..28].copy_from_slice(&(1u32 << 30).to_le_bytes());
    assert_eq!(ktx(&huge), Ktx2Error::BadFaceSize(1 << 30));
    assert!(matches!(ktx(&set(32, 6)), Ktx2Error::NotPlainCube { .. }));
    assert_eq!(ktx(&set(44, 2)), Ktx2Error::Supercompressed(2));
    assert!(matches!(ktx(&set(40, 40)), Ktx2Error::BadHeader(_)));
    let mut far = good.clone();
    far[80..88].copy_from_slice(&(u64::MAX - 8).to_le_bytes());
    assert!(matches!(ktx(&far), Ktx2Error::Truncated { .. }));
    let msg = err(&set(36, 1)).to_string();
    assert!(
        msg.contains("t.ktx2") && msg.contains("faceCount is 1"),
        "{msg}"
    );
    let msg = err(&set(12, 37)).to_string();
    assert!(msg.contains("vkFormat 37"), "{msg}");
    // Through the loader: a missing .ktx2 is a read error.
    assert!(matches!(
        Environment::load(Path::new("/nonexistent/sky.ktx2"), 1.0),
        Err(EnvironmentError::Read { .. })
    ));
    // Random corruptions and truncations: errors or sane environments, never a panic.
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let (mut ok, mut errors) = (0, 0);
    for i in 0..3000 {
        let mut b = good.clone();
        for _ in 0..1 + next() % 4 {
            let at = (next() % b.len() as u64) as usize;
            b[at] = next() as u8;
        }
        if i % 4 == 0 {
            b.truncate((next() % b.len() as u64) as usize);
        }
        match Environment::from_ktx2("fuzz.ktx2".into(), &b, 1.0) {
            Ok(env) => {
                assert!(
                    env.texels
                        .iter()
                        .flatten()
                        .all(|c| c.is_finite() && *c >= 0.0)
                );
                ok += 1;
            }
            Err(EnvironmentError::Ktx2 { .. }) => errors += 1,
            Err(e) => panic!("{e}"),
        }
    }
    eprintln!("fuzzed KTX2: {ok} loaded, {errors} rejected");
    assert!(ok > 0 && errors > 0);
}

/// The open room seen from below its missing ceiling, so both sky and surfaces show.
fn open_room_looking_up() -> Scene {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/reflection_room_open.gltf");
    let mut scene = lamplight::scene::load_gltf(&path).unwrap();
    scene.cameras.insert(
        0,
        camera_looking_at(Vec3::new(0.0, 1.2, 3.5), Vec3::new(0.0, 3.6, -1.5), 70.0),
    );
    scene
}

/// How far (FLIP mean) a forward method's frame may be from deferred-naive's under the
/// same environment.
const FORWARD_FLIP: f64 = 0.005;

/// The forward methods show the environment as the sky and light their surfaces with
/// it as the deferred ones do; the comparator fails a frame without the environment.
#[test]
fn forward_methods_show_the_sky_and_image_based_light_like_deferred() {
    use lamplight::frame::LightingMethod;
    let scene = open_room_looking_up();
    let env = Environment::load(&sky_path(), 1.0).unwrap().shared();
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let make = |method, env: Option<Arc<Environment>>| {
        let settings = ViewSettings {
            exposure: Exposure::Manual(1.0),
            lighting: method,
            ..ViewSettings::default()
        };
        FrameData::from_scene(&scene, W, H, settings).with_environment(env)
    };
    let deferred = make(LightingMethod::DeferredNaive, Some(env.clone()));
    let base = render(&mut r, &deferred, "environment_room_deferred");
    // The top centre pixel sees the sky through the open ceiling.
    let (_, d) = pixel_ray(&deferred, W / 2, 2);
    let sky = env.radiance(d);
    for method in [
        LightingMethod::ForwardNaive,
        LightingMethod::ForwardLists,
        LightingMethod::ForwardMultipass,
    ] {
        let f = make(method, Some(env.clone()));
        assert_eq!(r.render(&f).unwrap().method, method.name());
        let img = render(&mut r, &f, &format!("environment_room_{}", method.name()));
        let flip = lamplight::metrics::flip(&img, &base, 1.0).unwrap().mean;
        eprintln!(
            "{}: FLIP mean {flip:.5} against deferred-naive",
            method.name()
        );
        assert!(flip <= FORWARD_FLIP, "{}: FLIP {flip}", method.name());
        let px = img.get(W / 2, 2);
        assert!(
            ((px - sky).abs() / sky).max_element() < 0.05,
            "{px} vs sky {sky}"
        );
    }
    let without = make(LightingMethod::ForwardNaive, None);
    let img = render(&mut r, &without, "environment_room_forward_none");
    assert!(lamplight::metrics::flip(&img, &base, 1.0).unwrap().mean > FORWARD_FLIP);
}

/// `sky.hdr` plus a sun of `radius_deg` and `radiance`, towards `sun`.
fn sky_with_sun(radius_deg: f32, radiance: f32) -> Environment {
    let sky = Environment::load(&sky_path(), 1.0).unwrap();
    let sun = Vec3::new(0.35, 0.75, 0.55).normalize();
    let cos = radius_deg.to_radians().cos();
    let (w, h) = (sky.width, sky.height);
    let mut texels = sky.texels.clone();
    for y in 0..h {
        for x in 0..w {
            let d = lamplight::environment::texel_direction(x, y, w, h);
            if d.dot(sun) > cos {
                for c in &mut texels[(y * w + x) as usize] {
                    *c += radiance;
                }
            }
        }
    }
    Environment::from_texels(format!("sky + sun {radius_deg}"), w, h, texels, 1.0)
}

fn reference(f: &FrameData, spp: u32, seed: u64, effects: Effects, sampling: bool) -> HdrImage {
    let settings = ReferenceSettings {
        spp,
        seed,
        effects,
        environment_sampling: sampling,
        ..Default::default()
    };
    render_reference(f, &settings, false).unwrap()
}

/// The reference's environment importance sampling with MIS (issue #19): a white
/// Lambertian sphere under a uniform environment still returns it; with and without
/// it the reference converges to the same image; and at few samples under a sharp sun
/// it has far less error.
#[test]
fn reference_environment_sampling_keeps_the_mean_and_lowers_the_noise() {
    let scene = furnace_scene();
    let small = |env: Environment| {
        let settings = ViewSettings {
            exposure: Exposure::Manual(1.0),
            ..ViewSettings::default()
        };
        FrameData::from_scene(&scene, 192, 80, settings).with_environment(Some(Arc::new(env)))
    };
    // Furnace: a diffuse-only white sphere alone under a uniform white sky, through the
    // ambient term (no effects) and through paths (reflections, gi).
    let mut one = Scene::default();
    add(
        &mut one,
        sphere(48, 96),
        Material {
            base_color: [1.0; 4],
            metallic: 0.0,
            roughness: 0.5,
            ..Material::default()
        },
        Mat4::IDENTITY,
    );
    one.cameras.push(camera_looking_at(
        Vec3::new(0.0, 0.0, 4.0),
        Vec3::ZERO,
        40.0,
    ));
    let settings = ViewSettings {
        exposure: Exposure::Manual(1.0),
        ..ViewSettings::default()
    };
    let f = FrameData::from_scene(&one, 64, 64, settings)
        .with_environment(Some(Arc::new(Environment::uniform(Vec3::ONE, 1.0))));
    for effects in ["none", "reflections,gi=2"] {
        let settings = ReferenceSettings {
            spp: 16,
            effects: Effects::parse(effects).unwrap(),
            diffuse_only: true,
            ..Default::default()
        };
        let img = render_reference(&f, &settings, false).unwrap();
        let (mut sum, mut n) = (Vec3::ZERO, 0);
        for y in 0..64 {
            for x in 0..64 {
                let (o, d) = pixel_ray(&f, x, y);
                if (o + d * (-o).dot(d)).length() < 0.8 {
                    sum += img.get(x, y);
                    n += 1;
                }
            }
        }
        let err = (sum / n as f32 - Vec3::ONE).abs().max_element();
        eprintln!(
            "furnace with MIS, effects {effects}: the sphere's mean off by {err:.4} ({n} pixels)"
        );
        assert!(n > 500 && err < FURNACE_TOLERANCE, "{effects}: {err}");
    }
    // Same mean: a moderately sharp sun that BRDF sampling alone also converges on.
    let f = small(sky_with_sun(5.0, 60.0));
    for effects in ["none", "reflections"] {
        let e = Effects::parse(effects).unwrap();
        let mis = sphere_means(&f, &reference(&f, 128, 1, e, true));
        let bsdf = sphere_means(&f, &reference(&f, 512, 2, e, false));
        let worst = mis
            .iter()
            .flatten()
            .zip(bsdf.iter().flatten())
            .map(|(a, b)| ((*a - *b).abs() / b.max(Vec3::splat(0.05))).max_element())
            .fold(0.0f32, f32::max);
        eprintln!("effects {effects}: MIS vs BRDF sampling only, worst sphere {worst:.4}");
        assert!(worst < 0.05, "{effects}: {worst}");
    }
    // Less noise: a 2-degree sun of radiance 400, 8 spp against 256 spp with MIS.
    let f = small(sky_with_sun(2.0, 400.0));
    let e = Effects::parse("reflections").unwrap();
    let truth = reference(&f, 256, 3, e, true);
    let err = |img: &HdrImage| lamplight::metrics::relmse(img, &truth).unwrap().value;
    let (mis, bsdf) = (
        err(&reference(&f, 8, 4, e, true)),
        err(&reference(&f, 8, 5, e, false)),
    );
    eprintln!("8 spp relMSE against 256 spp: MIS {mis:.5}, BRDF sampling only {bsdf:.5}");
    assert!(mis < 0.5 * bsdf, "MIS {mis} vs {bsdf}");
}
