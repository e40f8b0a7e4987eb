//! Post-process anti-aliasing on the real driver, against supersampled ground truth:
//! the thin-geometry scene rendered at 4 × 4 the size and box-filtered down
//! (`metrics::box_downsample`, what `render --ssaa 16` does).

mod common;

use common::*;
use lamplight::frame::{AaEdges, AntiAliasing, DebugView, Exposure, FrameData, ViewSettings};
use lamplight::metrics::{box_downsample, flip_display};
use lamplight::render::HeadlessRenderer;
use lamplight::render::smaa_tables::{self, Crossing};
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

/// Every post-process mode and edge detection the tests below run.
const MODES: [(AntiAliasing, AaEdges); 6] = [
    (AntiAliasing::Fxaa, AaEdges::Luma),
    (AntiAliasing::Mlaa, AaEdges::Luma),
    (AntiAliasing::Smaa, AaEdges::Luma),
    (AntiAliasing::SmaaAnalytic, AaEdges::Luma),
    (AntiAliasing::Smaa, AaEdges::Depth),
    (AntiAliasing::Mlaa, AaEdges::Depth),
];

fn mode_settings((aa, edges): (AntiAliasing, AaEdges)) -> ViewSettings {
    ViewSettings {
        aa_edges: edges,
        ..settings(aa)
    }
}

fn mode_name((aa, edges): (AntiAliasing, AaEdges)) -> String {
    format!("{}_{}", aa.name(), edges.name())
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
    near_steps(img, |a, b| (luma(a) - luma(b)).abs() > threshold)
}

/// Pixels within one pixel (8-neighbourhood) of a pair of neighbours that `is_step`.
fn near_steps(
    img: &image::RgbaImage,
    is_step: impl Fn(&image::Rgba<u8>, &image::Rgba<u8>) -> bool,
) -> Vec<bool> {
    let (w, h) = (img.width() as i32, img.height() as i32);
    let l = |x: i32, y: i32| img.get_pixel(x.clamp(0, w - 1) as u32, y.clamp(0, h - 1) as u32);
    let mut step = vec![false; (w * h) as usize];
    for y in 0..h {
        for x in 0..w {
            let c = l(x, y);
            step[(y * w + x) as usize] = [(1, 0), (-1, 0), (0, 1), (0, -1)]
                .iter()
                .any(|(dx, dy)| is_step(c, l(x + dx, y + dy)));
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
    for mode in MODES {
        let name = mode_name(mode);
        let img = render(&mut r, &scene, 1, mode_settings(mode));
        save_image(&format!("aa_thin_{name}"), &img);
        let e = mae(&img, &truth);
        let f = flip_display(&img, &truth).unwrap().mean;
        eprintln!("{name}: MAE {e:.3} (off {base:.3}), FLIP {f:.5} (off {base_flip:.5})");
        // The comparison's bound, which the frame without anti-aliasing fails.
        let bound = 0.9 * base;
        assert!(
            e < bound,
            "{name}: MAE {e} against SSAA16, not below {bound}"
        );
        assert!(base >= bound);
        assert!(
            f < base_flip,
            "{name}: FLIP {f} not below no-AA's {base_flip}"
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
    let near_luma = near_edges(&off, 0.0155);
    // Depth edges blend across a geometric edge whatever its colour step: a pixel
    // changes by more than one level only beside a step of two or more in some channel.
    let near_colour = near_steps(&off, |a, b| (0..3).any(|c| a[c].abs_diff(b[c]) >= 2));
    for mode in MODES {
        let name = mode_name(mode);
        let near = if mode.1 == AaEdges::Depth {
            &near_colour
        } else {
            &near_luma
        };
        let img = render(&mut r, &scene, 1, mode_settings(mode));
        let mut changed = 0;
        for (i, (p, q)) in img.pixels().zip(off.pixels()).enumerate() {
            let d = (0..3).map(|c| p[c].abs_diff(q[c])).max().unwrap();
            if d > 1 {
                changed += 1;
                assert!(
                    near[i],
                    "{name}: pixel ({}, {}) changed by {d} with no edge within a pixel",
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
                    "{name}: pixel ({x}, {y}) channel {c} = {} outside its neighbourhood [{lo}, {hi}]",
                    p[c]
                );
            }
        }
        assert!(changed > 100, "{name} changed only {changed} pixels");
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
    let frame_edges = |aa, aa_edges| {
        FrameData::from_scene(
            &scene,
            W,
            H,
            ViewSettings {
                anti_aliasing: aa,
                aa_edges,
                ..common::settings()
            },
        )
    };
    let frame = |aa| frame_edges(aa, AaEdges::Luma);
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
    for mode @ (aa, edges) in MODES {
        let stats = r.render(&frame_edges(aa, edges)).unwrap();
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
                mode_name(mode)
            );
        }
        let img = r.read_image().unwrap();
        assert!(img.pixels().any(|p| p[0] > 20), "black frame");
        assert_eq!(
            mae(&img, &off),
            0.0,
            "{} changed a flat image",
            mode_name(mode)
        );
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

#[test]
fn area_texture_holds_the_trapezoids_of_simple_patterns() {
    let none = Crossing::from_code(0).unwrap();
    let out = Crossing::from_code(1).unwrap();
    let inside = Crossing::from_code(3).unwrap();
    let both = Crossing::from_code(4).unwrap();
    assert_eq!(Crossing::from_code(2), None);
    // (before, after, start, codes, closed form (inside, outside)). An L whose corner
    // (a crossing edge in this row) is at this pixel's start, 3 pixels to the run's far
    // end: the line falls from 1/2 at x = 0 to 0 at the centre x = 2, a trapezoid of
    // heights 1/2 and 1/4 over the pixel.
    let cases = [
        (0, 3, (inside, 3), (none, 0), (0.375, 0.0)),
        // The same L mirrored, into the neighbour's row at the end: heights 1/4 and 1/2.
        (3, 0, (none, 0), (out, 1), (0.0, 0.375)),
        // A long L: centre at x = 6, heights (6 - x) / 16 at x = 0 and 1.
        (2, 13, (inside, 3), (none, 0), (0.34375, 0.0)),
        // A Z two pixels long: a triangle from 1/2 to 0 over the first pixel.
        (0, 1, (inside, 3), (out, 1), (0.25, 0.0)),
        // ... and its second pixel takes the other triangle from the neighbour's side.
        (1, 0, (inside, 3), (out, 1), (0.0, 0.25)),
        // A U one pixel long: two triangles of 1/8 meeting at the pixel's centre.
        (0, 0, (inside, 3), (inside, 3), (0.25, 0.0)),
        // Past the centre of an L: nothing.
        (5, 0, (inside, 3), (none, 0), (0.0, 0.0)),
        // Both or no crossing edges: the edge stays where it is.
        (0, 4, (both, 4), (none, 0), (0.0, 0.0)),
        (2, 2, (none, 0), (both, 4), (0.0, 0.0)),
    ];
    let texture = smaa_tables::area_texture();
    let side = smaa_tables::AREA_SIZE as usize;
    let d = smaa_tables::AREA_DISTANCES;
    assert_eq!(texture.len(), side * side * 2);
    for (before, after, (start, sc), (end, ec), (want_in, want_out)) in cases {
        let (a_in, a_out) = smaa_tables::area(before, after, start, end);
        assert!(
            (a_in - want_in).abs() < 1e-12 && (a_out - want_out).abs() < 1e-12,
            "before {before}, after {after}, {start:?}, {end:?}: ({a_in}, {a_out}), not ({want_in}, {want_out})"
        );
        let (x, y) = ((sc * d + before) as usize, (ec * d + after) as usize);
        let texel = &texture[(y * side + x) * 2..][..2];
        for (got, want) in [(texel[0], want_in), (texel[1], want_out)] {
            assert!(
                (got as f64 - want * 255.0).abs() <= 0.5,
                "texel ({x}, {y}) holds {got}, not {want} × 255"
            );
        }
    }
    // No texel covers more than the half pixel the silhouette can move.
    for t in texture.chunks(2) {
        assert!(t[0] as u32 + t[1] as u32 <= 128, "{t:?}");
    }
}

#[test]
fn the_search_texture_decodes_bilinear_fetches_to_the_brute_force_run_ends() {
    // The shader's search along an edge: pairs of pixels read in one fetch weighted 3/4
    // on the pixel nearer the start and 7/8 on the run's row, decoded by the search
    // texture; against walking the row one pixel at a time. `own[i]`: pixel i has the
    // run's edge (`own_across`: the pixel across the edge has one, which must not
    // count); `cross[i]`, `cross_across[i]`: a crossing edge between pixel i - 1 and i
    // in the run's row, in the row across.
    let search = smaa_tables::search_texture();
    let n = smaa_tables::SEARCH_SIZE as usize;
    let decode = |own: [bool; 4], cross: [bool; 4], forwards: bool| {
        let code = |b: [bool; 4]| smaa_tables::search_code(b[0], b[1], b[2], b[3]) as usize;
        search[(code(cross) * n + code(own)) * 2 + forwards as usize] as i32 - 1
    };
    let mut seed = 0x2545_f491u32;
    let mut bit = |p: u32| {
        seed ^= seed << 13;
        seed ^= seed >> 17;
        seed ^= seed << 5;
        seed % 100 < p
    };
    let len = 40i32;
    for _ in 0..2000 {
        let own: Vec<bool> = (0..len).map(|_| bit(85)).collect();
        let own_across: Vec<bool> = (0..len).map(|_| bit(50)).collect();
        let cross_in: Vec<bool> = (0..len).map(|i| i > 0 && bit(7)).collect();
        let cross_across: Vec<bool> = (0..len).map(|i| i > 0 && bit(5)).collect();
        let p = 20i32;
        if !own[p as usize] {
            continue;
        }
        let o = |i: i32| own[i as usize];
        let c = |i: i32| cross_in[i as usize] || cross_across[i as usize];
        let fetch = |a: i32, b: i32| {
            let (a, b) = (a as usize, b as usize);
            (
                [own[a], own[b], own_across[a], own_across[b]],
                [cross_in[a], cross_in[b], cross_across[a], cross_across[b]],
            )
        };
        let open =
            |(own, cross): ([bool; 4], [bool; 4])| own[0] && own[1] && !cross.iter().any(|c| *c);
        // Brute force, as `orthogonal` walks (up to 16 pixels each way).
        let mut start = p;
        while p - start < 15 && !c(start) && o(start - 1) {
            start -= 1;
        }
        let mut end = p;
        while end - p < 16 && !c(end + 1) && o(end + 1) {
            end += 1;
        }
        // Bilinear: backwards pairs (q - 1, q), forwards (q, q + 1), eight fetches each.
        let mut q = p;
        for _ in 1..8 {
            if !open(fetch(q, q - 1)) {
                break;
            }
            q -= 2;
        }
        let (own_q, cross_q) = fetch(q, q - 1);
        let s = q - decode(own_q, cross_q, false);
        let mut q = p + 1;
        for _ in 1..8 {
            if !open(fetch(q, q + 1)) {
                break;
            }
            q += 2;
        }
        let (own_q, cross_q) = fetch(q, q + 1);
        let e = q + decode(own_q, cross_q, true);
        assert_eq!(
            (s, e),
            (start, end),
            "own {own:?}, crossing {cross_in:?}, {cross_across:?}"
        );
    }
}

#[test]
fn depth_edges_find_a_step_between_surfaces_of_nearly_one_colour_that_luma_misses() {
    // A tilted square 3 m in front of a wall, both facing the camera and lit head-on:
    // along any pixel's ray both have the same normal, light and view direction, so
    // their colours differ only by their albedos (0.45 and 0.5, a step well under the
    // luma threshold of 0.1). The depth steps by 30 %.
    use glam::{Mat4, Vec3};
    use lamplight::scene::{LightKind, Material, SceneLight};
    let mut scene = lamplight::scene::Scene::default();
    let face_camera = Mat4::from_rotation_x(std::f32::consts::FRAC_PI_2);
    let grey = |v: f32| Material {
        base_color: [v, v, v, 1.0],
        ..Material::default()
    };
    add(&mut scene, plane(20.0), grey(0.5), face_camera);
    add(
        &mut scene,
        plane(1.5),
        grey(0.45),
        Mat4::from_translation(Vec3::new(0.0, 0.0, 3.0))
            * Mat4::from_rotation_z(0.35)
            * face_camera,
    );
    scene.lights.push(SceneLight {
        name: "sun".into(),
        kind: LightKind::Directional {
            color: Vec3::ONE,
            illuminance: 3.0,
        },
        world: Mat4::IDENTITY,
    });
    scene.cameras.push(camera_looking_at(
        Vec3::new(0.0, 0.0, 10.0),
        Vec3::ZERO,
        40.0,
    ));
    let mut r = HeadlessRenderer::new(&gpu());
    let mut draw = |aa, aa_edges| {
        let s = ViewSettings {
            anti_aliasing: aa,
            aa_edges,
            ..common::settings()
        };
        render(&mut r, &scene, 1, s)
    };
    let off = draw(AntiAliasing::Off, AaEdges::Luma);
    save_image("aa_depth_step_off", &off);
    // The precondition: a visible step, under the luma threshold.
    let (centre, corner) = (off.get_pixel(W / 2, H / 2), off.get_pixel(4, 4));
    let step = (luma(centre) - luma(corner)).abs();
    assert!(
        (0.01..0.08).contains(&step),
        "luma step {step} between the square and the wall"
    );
    let near = near_edges(&off, 0.5 * step);
    let silhouette = near.iter().filter(|n| **n).count();
    assert!(
        silhouette > 200,
        "{silhouette} pixels near the square's outline"
    );
    let changed = |img: &image::RgbaImage| -> Vec<usize> {
        img.pixels()
            .zip(off.pixels())
            .enumerate()
            .filter(|(_, (p, q))| (0..3).any(|c| p[c].abs_diff(q[c]) > 0))
            .map(|(i, _)| i)
            .collect()
    };
    for aa in [AntiAliasing::Smaa, AntiAliasing::Mlaa] {
        let luma_edges = draw(aa, AaEdges::Luma);
        assert!(
            changed(&luma_edges).is_empty(),
            "{}: luma edges found the step",
            aa.name()
        );
        let depth_edges = draw(aa, AaEdges::Depth);
        save_image(&format!("aa_depth_step_{}", aa.name()), &depth_edges);
        let moved = changed(&depth_edges);
        assert!(
            moved.len() > 50,
            "{}: depth edges changed only {} pixels",
            aa.name(),
            moved.len()
        );
        for i in moved {
            assert!(
                near[i],
                "{}: pixel ({}, {}) changed away from the step",
                aa.name(),
                i as u32 % W,
                i as u32 / W
            );
        }
    }
}
