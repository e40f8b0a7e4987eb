//! Post-process anti-aliasing on the real driver, against supersampled ground truth:
//! the thin-geometry scene rendered at 4 × 4 the size and box-filtered down
//! (`metrics::box_downsample`, what `render --ssaa 16` does).

mod common;

use common::*;
use lamplight::frame::{AntiAliasing, DebugView, Exposure, FrameData, ViewSettings};
use lamplight::metrics::{box_downsample, flip_display};
use lamplight::render::HeadlessRenderer;
use lamplight::scene::Scene;
use std::path::Path;

const W: u32 = 320;
const H: u32 = 180;

fn thin() -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/thin_geometry.gltf");
    lamplight::scene::load_gltf(&path).expect("the thin-geometry scene loads")
}

fn settings(aa: AntiAliasing) -> ViewSettings {
    ViewSettings {
        anti_aliasing: aa,
        exposure: Exposure::Ev100(2.4),
        ..common::settings()
    }
}

fn render(r: &mut HeadlessRenderer, scene: &Scene, k: u32, s: ViewSettings) -> image::RgbaImage {
    let frame = FrameData::from_scene(scene, W * k, H * k, s);
    r.render(&frame).expect("frame renders");
    r.read_image().expect("readback")
}

/// Mean absolute difference of two images over RGB, in 8-bit steps.
fn mae(a: &image::RgbaImage, b: &image::RgbaImage) -> f64 {
    let sum: u64 = a
        .pixels()
        .zip(b.pixels())
        .map(|(p, q)| (0..3).map(|c| p[c].abs_diff(q[c]) as u64).sum::<u64>())
        .sum();
    sum as f64 / (a.width() * a.height() * 3) as f64
}

/// Display luma of a pixel, 0..1.
fn luma(p: &image::Rgba<u8>) -> f32 {
    (0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32) / 255.0
}

/// Pixels within one pixel (8-neighbourhood) of a luma step above `threshold`.
fn near_edges(img: &image::RgbaImage, threshold: f32) -> Vec<bool> {
    let (w, h) = (img.width() as i32, img.height() as i32);
    let l =
        |x: i32, y: i32| luma(img.get_pixel(x.clamp(0, w - 1) as u32, y.clamp(0, h - 1) as u32));
    let mut step = vec![false; (w * h) as usize];
    for y in 0..h {
        for x in 0..w {
            let c = l(x, y);
            step[(y * w + x) as usize] = [(1, 0), (-1, 0), (0, 1), (0, -1)]
                .iter()
                .any(|(dx, dy)| (c - l(x + dx, y + dy)).abs() > threshold);
        }
    }
    let mut near = vec![false; step.len()];
    for y in 0..h {
        for x in 0..w {
            near[(y * w + x) as usize] = (-1..=1).any(|dy| {
                (-1..=1).any(|dx| {
                    let (u, v) = (x + dx, y + dy);
                    u >= 0 && v >= 0 && u < w && v < h && step[(v * w + u) as usize]
                })
            });
        }
    }
    near
}

#[test]
fn every_mode_lowers_the_error_against_ssaa16_and_the_comparison_catches_no_aa() {
    let scene = thin();
    let mut r = HeadlessRenderer::new(&gpu());
    let truth = box_downsample(&render(&mut r, &scene, 4, settings(AntiAliasing::Off)), 4);
    save_image("aa_thin_ssaa16", &truth);
    let off = render(&mut r, &scene, 1, settings(AntiAliasing::Off));
    let base = mae(&off, &truth);
    let base_flip = flip_display(&off, &truth).unwrap().mean;
    // Not black, not flat: the scene is lit and has edges to anti-alias.
    let mean_luma = off.pixels().map(luma).sum::<f32>() / (W * H) as f32;
    assert!((0.15..0.85).contains(&mean_luma), "mean luma {mean_luma}");
    assert!(base > 0.3, "no aliasing to measure: MAE {base}");
    for aa in [AntiAliasing::Fxaa, AntiAliasing::Mlaa, AntiAliasing::Smaa] {
        let img = render(&mut r, &scene, 1, settings(aa));
        save_image(&format!("aa_thin_{}", aa.name()), &img);
        let e = mae(&img, &truth);
        let f = flip_display(&img, &truth).unwrap().mean;
        eprintln!(
            "{}: MAE {e:.3} (off {base:.3}), FLIP {f:.5} (off {base_flip:.5})",
            aa.name()
        );
        // The comparison's bound, which the frame without anti-aliasing fails.
        let bound = 0.9 * base;
        assert!(
            e < bound,
            "{}: MAE {e} against SSAA16, not below {bound}",
            aa.name()
        );
        assert!(base >= bound);
        assert!(
            f < base_flip,
            "{}: FLIP {f} not below no-AA's {base_flip}",
            aa.name()
        );
    }
}

#[test]
fn anti_aliasing_changes_only_pixels_next_to_edges_and_moves_no_edge() {
    let scene = thin();
    let mut r = HeadlessRenderer::new(&gpu());
    let off = render(&mut r, &scene, 1, settings(AntiAliasing::Off));
    // FXAA's lowest contrast is 0.0312 over the pixel and its four neighbours, so a step
    // of half that to a neighbour; MLAA's threshold is 0.1.
    let near = near_edges(&off, 0.0155);
    for aa in [AntiAliasing::Fxaa, AntiAliasing::Mlaa, AntiAliasing::Smaa] {
        let img = render(&mut r, &scene, 1, settings(aa));
        let mut changed = 0;
        for (i, (p, q)) in img.pixels().zip(off.pixels()).enumerate() {
            let d = (0..3).map(|c| p[c].abs_diff(q[c])).max().unwrap();
            if d > 1 {
                changed += 1;
                assert!(
                    near[i],
                    "{}: pixel ({}, {}) changed by {d} with no edge within a pixel",
                    aa.name(),
                    i as u32 % W,
                    i as u32 / W
                );
            }
            // A pixel is blended with its neighbours, never replaced by a colour from
            // further away: it stays within the range its 3x3 neighbourhood spans.
            let (x, y) = (i as i32 % W as i32, i as i32 / W as i32);
            for c in 0..3 {
                let (mut lo, mut hi) = (255u8, 0u8);
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let v = off.get_pixel(
                            (x + dx).clamp(0, W as i32 - 1) as u32,
                            (y + dy).clamp(0, H as i32 - 1) as u32,
                        )[c];
                        lo = lo.min(v);
                        hi = hi.max(v);
                    }
                }
                assert!(
                    p[c] + 1 >= lo && p[c] <= hi.saturating_add(1),
                    "{}: pixel ({x}, {y}) channel {c} = {} outside its neighbourhood [{lo}, {hi}]",
                    aa.name(),
                    p[c]
                );
            }
        }
        assert!(changed > 100, "{} changed only {changed} pixels", aa.name());
    }
}

#[test]
fn a_flat_image_is_unchanged_and_the_pass_reports_why_it_is_skipped() {
    // The plane filling the view under a distant light: smooth shading, no edges.
    let scene = plane_scene(
        lamplight::scene::Material::default(),
        lamplight::scene::LightKind::Point {
            color: glam::Vec3::ONE,
            intensity: 500.0,
            range: 100.0,
            radius: 0.0,
        },
        glam::Mat4::from_translation(glam::Vec3::new(0.0, 20.0, 0.0)),
    );
    let mut r = HeadlessRenderer::new(&gpu());
    let frame = |aa| {
        FrameData::from_scene(
            &scene,
            W,
            H,
            ViewSettings {
                anti_aliasing: aa,
                ..common::settings()
            },
        )
    };
    // The default, `auto`: SMAA on a hardware GPU, off with its reason on a CPU adapter.
    assert_eq!(ViewSettings::default().anti_aliasing, AntiAliasing::Auto);
    assert_eq!(AntiAliasing::Auto.resolve(false), AntiAliasing::Smaa);
    assert_eq!(AntiAliasing::Auto.resolve(true), AntiAliasing::Off);
    assert_eq!(AntiAliasing::Fxaa.resolve(true), AntiAliasing::Fxaa);
    let stats = r.render(&frame(AntiAliasing::Auto)).unwrap();
    let ran = |stats: &lamplight::render::FrameStats, name: &str| {
        stats.passes.iter().any(|p| p.name == name && p.ran)
    };
    if gpu().is_cpu() {
        let pass = stats.passes.iter().find(|p| p.name == "antialias").unwrap();
        let reason = pass.reason.as_deref().unwrap_or("");
        assert!(!pass.ran && reason.contains("CPU adapter"), "{reason}");
    } else {
        assert!(ran(&stats, "aa_blend"), "auto runs SMAA on a hardware GPU");
    }
    let stats = r.render(&frame(AntiAliasing::Off)).unwrap();
    let pass = stats.passes.iter().find(|p| p.name == "antialias").unwrap();
    assert!(!pass.ran);
    assert_eq!(pass.reason.as_deref(), Some("anti-aliasing is off"));
    let off = r.read_image().unwrap();
    for aa in [AntiAliasing::Fxaa, AntiAliasing::Mlaa, AntiAliasing::Smaa] {
        let stats = r.render(&frame(aa)).unwrap();
        let ran: Vec<_> = stats
            .passes
            .iter()
            .filter(|p| p.ran)
            .map(|p| p.name)
            .collect();
        let expected: &[&str] = if aa == AntiAliasing::Fxaa {
            &["antialias"]
        } else {
            &["aa_edges", "aa_weights", "aa_blend"]
        };
        for name in expected {
            assert!(
                ran.contains(name),
                "{}: {name} did not run: {ran:?}",
                aa.name()
            );
        }
        let img = r.read_image().unwrap();
        assert!(img.pixels().any(|p| p[0] > 20), "black frame");
        assert_eq!(mae(&img, &off), 0.0, "{} changed a flat image", aa.name());
    }
    // A debug view replaces the lit image, and anti-aliasing with it.
    let stats = r
        .render(&FrameData::from_scene(
            &scene,
            W,
            H,
            ViewSettings {
                anti_aliasing: AntiAliasing::Smaa,
                debug_view: DebugView::Normal,
                ..common::settings()
            },
        ))
        .unwrap();
    let pass = stats.passes.iter().find(|p| p.name == "aa_edges").unwrap();
    assert!(!pass.ran && pass.reason.as_deref().unwrap().contains("debug view"));
}

#[test]
fn box_downsample_averages_in_linear_light() {
    // Black and white 2x2 blocks average to 50 % linear, sRGB 188, not 128.
    let img = image::RgbaImage::from_fn(4, 2, |x, _| {
        let v = if x % 2 == 0 { 0 } else { 255 };
        image::Rgba([v, v, v, 255])
    });
    let small = box_downsample(&img, 2);
    assert_eq!(small.dimensions(), (2, 1));
    for p in small.pixels() {
        assert_eq!(p.0, [188, 188, 188, 255]);
    }
}
