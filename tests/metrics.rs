//! Error metrics: zero for identical images, large for clearly wrong ones, small for a 1-LSB
//! change (so thresholds on them mean something), and typed errors for bad inputs.

use lamplight::hdr::HdrImage;
use lamplight::metrics::{self, MetricError, Which};

const W: u32 = 96;
const H: u32 = 64;

/// A smooth gradient with some detail, radiance 0..~2.
fn scene_like() -> HdrImage {
    let mut img = HdrImage::new(W, H);
    for y in 0..H {
        for x in 0..W {
            let u = x as f32 / W as f32;
            let v = y as f32 / H as f32;
            let check = if (x / 8 + y / 8) % 2 == 0 { 0.3 } else { 0.0 };
            img.pixels[(y * W + x) as usize] = [1.5 * u + check, 0.8 * v + 0.1, 0.4 + check * u];
        }
    }
    img
}

fn map(img: &HdrImage, f: impl Fn(u32, u32, [f32; 3]) -> [f32; 3]) -> HdrImage {
    let mut out = img.clone();
    for y in 0..img.height {
        for x in 0..img.width {
            let i = (y * img.width + x) as usize;
            out.pixels[i] = f(x, y, img.pixels[i]);
        }
    }
    out
}

/// Deterministic noise in -1..1.
fn noise(x: u32, y: u32, c: u32) -> f32 {
    let mut h =
        x.wrapping_mul(0x9E37_79B9) ^ y.wrapping_mul(0x85EB_CA6B) ^ c.wrapping_mul(0xC2B2_AE35);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2C1B_3C6D);
    h ^= h >> 12;
    (h & 0xFFFF) as f32 / 32767.5 - 1.0
}

fn wrong_images(r: &HdrImage) -> Vec<(&'static str, HdrImage)> {
    vec![
        ("inverted", map(r, |_, _, p| p.map(|c| (2.0 - c).max(0.0)))),
        (
            "shifted",
            map(r, |x, y, _| r.get((x + 8) % W, (y + 5) % H).to_array()),
        ),
        (
            "noise",
            map(r, |x, y, p| {
                std::array::from_fn(|c| (p[c] * (1.0 + 0.8 * noise(x, y, c as u32))).max(0.0))
            }),
        ),
    ]
}

/// The display image with one code value added to every channel (clamped at 255).
fn one_lsb(display: &image::RgbaImage) -> image::RgbaImage {
    let mut out = display.clone();
    for p in out.pixels_mut() {
        for c in 0..3 {
            p.0[c] = if p.0[c] == 255 { 254 } else { p.0[c] + 1 };
        }
    }
    out
}

#[test]
fn identical_images_have_no_error() {
    let r = scene_like();
    let f = metrics::flip(&r, &r, 1.0).unwrap();
    assert_eq!((f.mean, f.p50, f.p95, f.max), (0.0, 0.0, 0.0, 0.0));
    let p = metrics::psnr(&r, &r, 1.0).unwrap();
    assert_eq!(p.db, f64::INFINITY);
    assert_eq!(p.mse, 0.0);
    let m = metrics::relmse(&r, &r).unwrap();
    assert_eq!(m.value, 0.0);
    let all = metrics::all(&r, &r, 1.0).unwrap();
    assert_eq!(all.flip.mean, 0.0);
    assert_eq!(all.psnr.db, f64::INFINITY);
    assert_eq!(all.relmse.value, 0.0);
}

#[test]
fn clearly_wrong_images_have_large_error() {
    let r = scene_like();
    for (name, t) in wrong_images(&r) {
        let f = metrics::flip(&t, &r, 1.0).unwrap();
        let p = metrics::psnr(&t, &r, 1.0).unwrap();
        let m = metrics::relmse(&t, &r).unwrap();
        eprintln!(
            "{name}: FLIP mean {:.4} p95 {:.4}, PSNR {:.2} dB, relMSE {:.4}",
            f.mean, f.p95, p.db, m.value
        );
        assert!(f.mean > 0.1, "{name}: FLIP mean {}", f.mean);
        assert!(f.max <= 1.0 && f.p50 <= f.p95 && f.p95 <= f.max);
        assert!(p.db < 25.0, "{name}: PSNR {} dB", p.db);
        assert!(m.value > 0.05, "{name}: relMSE {}", m.value);
    }
}

#[test]
fn one_lsb_change_has_small_error() {
    let r = scene_like();
    let display = r.to_display(1.0);
    let nudged = one_lsb(&display);
    let f = metrics::flip_display(&nudged, &display).unwrap();
    let p = metrics::psnr_display(&nudged, &display).unwrap();
    // Radiance 1/255 brighter: relative error 1/255 per channel.
    let t = map(&r, |_, _, p| p.map(|c| c * (1.0 + 1.0 / 255.0)));
    let m = metrics::relmse(&t, &r).unwrap();
    eprintln!(
        "1 LSB: FLIP mean {:.5} max {:.5}, PSNR {:.2} dB, relMSE {:.3e}",
        f.mean, f.max, p.db, m.value
    );
    // ꟻLIP compresses colour differences with a power of 0.7, so even 1 LSB everywhere is
    // about 0.03: still well under the clearly wrong images' 0.1 and more.
    assert!(f.mean > 0.0 && f.mean < 0.05, "FLIP mean {}", f.mean);
    assert!(p.db > 48.0 && p.db.is_finite(), "PSNR {} dB", p.db);
    assert!(m.value > 0.0 && m.value < 2e-5, "relMSE {}", m.value);
}

#[test]
fn size_mismatch_is_a_typed_error() {
    let a = HdrImage::new(8, 4);
    let b = HdrImage::new(4, 8);
    let want = MetricError::SizeMismatch {
        test: (8, 4),
        reference: (4, 8),
    };
    assert_eq!(metrics::flip(&a, &b, 1.0).unwrap_err(), want);
    assert_eq!(metrics::psnr(&a, &b, 1.0).unwrap_err(), want);
    assert_eq!(metrics::relmse(&a, &b).unwrap_err(), want);
    assert_eq!(
        metrics::flip_display(&a.to_display(1.0), &b.to_display(1.0)).unwrap_err(),
        want
    );
    assert!(want.to_string().contains("8x4"));
    let mut short = HdrImage::new(8, 4);
    short.pixels.pop();
    assert!(matches!(
        metrics::relmse(&short, &a),
        Err(MetricError::BadBuffer { len: 31, .. })
    ));
    assert!(matches!(
        metrics::psnr(&HdrImage::new(0, 4), &HdrImage::new(0, 4), 1.0),
        Err(MetricError::Empty { .. })
    ));
}

#[test]
fn non_finite_inputs_are_typed_errors_naming_the_count() {
    let r = scene_like();
    let mut t = r.clone();
    t.pixels[3][0] = f32::NAN;
    t.pixels[10][2] = f32::NAN;
    t.pixels[10][1] = f32::NAN;
    t.pixels[50][1] = f32::INFINITY;
    let want = MetricError::NonFinite {
        image: Which::Test,
        pixels: 3,
    };
    assert_eq!(metrics::flip(&t, &r, 1.0).unwrap_err(), want);
    assert_eq!(metrics::psnr(&t, &r, 1.0).unwrap_err(), want);
    assert_eq!(metrics::relmse(&t, &r).unwrap_err(), want);
    assert!(want.to_string().contains("3 pixel"));
    assert_eq!(
        metrics::relmse(&r, &t).unwrap_err(),
        MetricError::NonFinite {
            image: Which::Reference,
            pixels: 3
        }
    );
}

#[test]
fn heatmaps_have_the_image_size_and_show_a_localised_error() {
    let r = scene_like();
    // A bright 10x10 patch.
    let t = map(&r, |x, y, p| {
        if (40..50).contains(&x) && (20..30).contains(&y) {
            [5.0, 5.0, 5.0]
        } else {
            p
        }
    });
    let all = metrics::all(&t, &r, 1.0).unwrap();
    let black = metrics::magma()[0];
    for (name, m) in [
        ("flip", &all.flip.error_map),
        ("psnr", &all.psnr.error_map),
        ("relmse", &all.relmse.error_map),
    ] {
        let img = metrics::heatmap(m);
        assert_eq!(img.dimensions(), (W, H), "{name}");
        let at = |x, y| {
            let p = img.get_pixel(x, y).0;
            [p[0], p[1], p[2]]
        };
        assert_ne!(at(45, 25), black, "{name}: the patch shows");
        assert_eq!(at(2, 2), black, "{name}: far from the patch is error-free");
        assert_eq!(at(90, 60), black, "{name}");
    }
    let path = std::env::temp_dir().join(format!("lamplight-heatmap-{}.png", std::process::id()));
    metrics::heatmap_png(&all.flip.error_map, &path).unwrap();
    let back = image::open(&path).unwrap();
    assert_eq!((back.width(), back.height()), (W, H));
    std::fs::remove_file(path).unwrap();
}

#[test]
fn compare_command_prints_all_metrics_and_writes_a_heatmap() {
    let dir = std::env::temp_dir().join(format!("lamplight-compare-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let r = scene_like();
    let t = map(&r, |x, y, p| if x < 20 && y < 20 { [3.0; 3] } else { p });
    let (a, b, c) = (dir.join("t.exr"), dir.join("r.png"), dir.join("small.png"));
    t.save_exr(&a).unwrap();
    lamplight::io::write_png(&b, &r.to_display(1.0)).unwrap();
    lamplight::io::write_png(&c, &HdrImage::new(4, 4).to_display(1.0)).unwrap();
    let heat = dir.join("heat.png");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_lamplight"))
        .args([
            "compare",
            a.to_str().unwrap(),
            b.to_str().unwrap(),
            "--heatmap",
        ])
        .arg(&heat)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("FLIP    mean") && stdout.contains(" dB"),
        "{stdout}"
    );
    // An EXR against a display PNG: relMSE would compare unlike domains.
    assert!(stdout.contains("relMSE  n/a"), "{stdout}");
    assert_eq!(image::open(&heat).unwrap().width(), W);

    let out = std::process::Command::new(env!("CARGO_BIN_EXE_lamplight"))
        .args(["compare", b.to_str().unwrap(), c.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("sizes differ"), "{stderr}");
    std::fs::remove_dir_all(dir).unwrap();
}
