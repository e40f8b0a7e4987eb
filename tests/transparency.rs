//! The transparency pass on the real driver: blended panes against closed-form blends of
//! the renderer's own opaque images, against the CPU reference's exact per-fragment
//! order, across lighting methods, and its batching and skip reasons.

mod common;

use common::{add, camera_looking_at, compare_bracket, gpu, save_image, unit_box};
use glam::{Mat4, Quat, Vec3};
use lamplight::frame::{FrameData, LightingMethod, ShadowSettings, Transparency, ViewSettings};
use lamplight::render::HeadlessRenderer;
use lamplight::scene::{AlphaMode, LightKind, Material, MeshData, Scene, SceneLight};

const W: u32 = 160;
const H: u32 = 120;

/// A `w` × `h` quad in the XY plane facing +Z.
fn quad(w: f32, h: f32) -> MeshData {
    let (x, y) = (w / 2.0, h / 2.0);
    MeshData::new(
        "quad",
        vec![[-x, -y, 0.0], [x, -y, 0.0], [x, y, 0.0], [-x, y, 0.0]],
        Some(vec![[0.0, 0.0, 1.0]; 4]),
        None,
        vec![0, 1, 2, 0, 2, 3],
    )
}

fn lit(rgb: [f32; 3]) -> Material {
    Material {
        base_color: [rgb[0], rgb[1], rgb[2], 1.0],
        roughness: 0.5,
        ..Default::default()
    }
}

fn glass(rgb: [f32; 3], alpha: f32) -> Material {
    Material {
        base_color: [rgb[0], rgb[1], rgb[2], alpha],
        roughness: 0.3,
        alpha_mode: AlphaMode::Blend,
        ..Default::default()
    }
}

fn unlit_glass(rgb: [f32; 3], alpha: f32) -> Material {
    Material {
        unlit: true,
        double_sided: true,
        ..glass(rgb, alpha)
    }
}

fn point(at: Vec3, intensity: f32, range: f32) -> SceneLight {
    SceneLight {
        name: "light".into(),
        kind: LightKind::Point {
            color: Vec3::ONE,
            intensity,
            range,
            radius: 0.0,
        },
        world: Mat4::from_translation(at),
    }
}

/// A lit wall at z = −2 filling the view from (0, 0, 4), one light in front of it, and a
/// 2 m pane of `pane` at the origin when given.
fn wall_scene(pane: Option<Material>) -> Scene {
    let mut s = Scene::default();
    add(
        &mut s,
        quad(40.0, 40.0),
        lit([0.6, 0.6, 0.6]),
        Mat4::from_translation(Vec3::new(0.0, 0.0, -2.0)),
    );
    if let Some(m) = pane {
        add(&mut s, quad(2.0, 2.0), m, Mat4::IDENTITY);
    }
    s.lights.push(point(Vec3::new(0.8, 1.0, 2.0), 6.0, 30.0));
    s.cameras.push(camera_looking_at(
        Vec3::new(0.0, 0.0, 4.0),
        Vec3::ZERO,
        50.0,
    ));
    s
}

fn settings(method: LightingMethod, mode: Transparency) -> ViewSettings {
    ViewSettings {
        lighting: method,
        transparency: mode,
        ..ViewSettings::default()
    }
}

/// Renders `scene` keeping HDR; returns the HDR pixels, the display image and the stats.
fn render(
    r: &mut HeadlessRenderer,
    scene: &Scene,
    s: ViewSettings,
) -> (
    Vec<[f32; 3]>,
    image::RgbaImage,
    lamplight::render::FrameStats,
) {
    let frame = FrameData::from_scene(scene, W, H, s);
    r.keep_hdr(true);
    let stats = r.render(&frame).expect("render");
    (
        r.read_hdr().expect("hdr").pixels,
        r.read_image().expect("image"),
        stats,
    )
}

fn blend(a: f32, over: &[f32; 3], under: &[f32; 3]) -> [f32; 3] {
    std::array::from_fn(|k| a * over[k] + (1.0 - a) * under[k])
}

#[test]
fn a_single_pane_is_the_closed_form_blend_of_its_opaque_self_over_the_background() {
    let mut r = HeadlessRenderer::new(&gpu());
    let colour = [0.9, 0.3, 0.2];
    let alpha = 0.4;
    let s = settings(LightingMethod::DeferredNaive, Transparency::Sorted);
    let (background, _, _) = render(&mut r, &wall_scene(None), s);
    let opaque_pane = Material {
        alpha_mode: AlphaMode::Opaque,
        ..glass(colour, alpha)
    };
    let (opaque, _, _) = render(&mut r, &wall_scene(Some(opaque_pane)), s);
    let expected: Vec<[f32; 3]> = background
        .iter()
        .zip(&opaque)
        .map(|(b, p)| if p == b { *b } else { blend(alpha, p, b) })
        .collect();
    let wrong: Vec<[f32; 3]> = background
        .iter()
        .zip(&opaque)
        .map(|(b, p)| {
            if p == b {
                *b
            } else {
                blend(alpha + 0.05, p, b)
            }
        })
        .collect();
    let covered = background
        .iter()
        .zip(&opaque)
        .filter(|(b, p)| b != p)
        .count();
    assert!(
        covered > (W * H / 8) as usize,
        "the pane covers {covered} pixels"
    );
    for method in [
        LightingMethod::DeferredNaive,
        LightingMethod::DeferredClustered,
        LightingMethod::ForwardLists,
    ] {
        for mode in Transparency::ALL {
            let (hdr, img, stats) = render(
                &mut r,
                &wall_scene(Some(glass(colour, alpha))),
                settings(method, mode),
            );
            save_image(
                &format!("transparency_single_{}_{}", method.name(), mode.name()),
                &img,
            );
            assert!(stats.pass("transparent").is_some_and(|p| p.ran) || mode == Transparency::Oit);
            assert_eq!(stats.transparency.instances, 1);
            // f16 HDR: a few roundings of 2^-11 relative.
            let c = compare_bracket(&hdr, &expected, &expected, 3e-3, 2e-4);
            assert_eq!(c.failures, 0, "{} {}: {c:?}", method.name(), mode.name());
            // The comparator sees a pane blended with another alpha.
            let c = compare_bracket(&hdr, &wrong, &wrong, 3e-3, 2e-4);
            assert!(c.failures > covered / 2, "{c:?}");
        }
    }
}

#[test]
fn a_fully_transparent_pane_changes_nothing() {
    let mut r = HeadlessRenderer::new(&gpu());
    for mode in Transparency::ALL {
        let s = settings(LightingMethod::DeferredClustered, mode);
        let (without, img_without, _) = render(&mut r, &wall_scene(None), s);
        let (with, img_with, stats) =
            render(&mut r, &wall_scene(Some(glass([1.0, 0.0, 0.0], 0.0))), s);
        assert_eq!(stats.transparency.instances, 1, "the pane was drawn");
        assert!(without == with, "{}: HDR changed", mode.name());
        assert!(img_without == img_with, "{}: display changed", mode.name());
        // And a pane that is not fully transparent does change it (the check can fail).
        let (some, _, _) = render(&mut r, &wall_scene(Some(glass([1.0, 0.0, 0.0], 0.02))), s);
        assert!(some != without);
    }
}

#[test]
fn a_frame_without_blended_instances_skips_the_pass_and_says_why() {
    let mut r = HeadlessRenderer::new(&gpu());
    let (_, _, stats) = render(
        &mut r,
        &wall_scene(Some(lit([0.5, 0.5, 0.5]))),
        settings(LightingMethod::Auto, Transparency::Sorted),
    );
    let p = stats.pass("transparent").expect("listed");
    assert!(!p.ran);
    assert!(
        p.reason
            .as_deref()
            .is_some_and(|r| r.contains("no visible blended")),
        "{p:?}"
    );
    assert_eq!(stats.transparency.instances, 0);
    let (_, _, stats) = render(
        &mut r,
        &wall_scene(Some(glass([0.5, 0.5, 0.5], 0.5))),
        settings(LightingMethod::Auto, Transparency::Oit),
    );
    for name in ["transparent_accumulate", "transparent_composite"] {
        assert!(
            stats.pass(name).is_some_and(|p| p.ran),
            "{name}: {:?}",
            stats.passes
        );
    }
}

/// A pane at the origin with a short-range light 0.3 m in front of it and a wall 6 m
/// behind, out of the light's range: no opaque pixel is lit by it.
fn light_only_the_pane_sees(with_light: bool) -> Scene {
    let mut s = Scene::default();
    add(
        &mut s,
        quad(60.0, 60.0),
        lit([0.7, 0.7, 0.7]),
        Mat4::from_translation(Vec3::new(0.0, 0.0, -6.0)),
    );
    add(
        &mut s,
        quad(2.0, 2.0),
        glass([0.8, 0.8, 0.9], 0.5),
        Mat4::IDENTITY,
    );
    // A dim far light so the wall is not black.
    s.lights.push(point(Vec3::new(0.0, 3.0, -3.0), 2.0, 8.0));
    if with_light {
        s.lights.push(point(Vec3::new(0.0, 0.0, 0.3), 0.5, 1.2));
    }
    s.cameras.push(camera_looking_at(
        Vec3::new(0.0, 0.0, 4.0),
        Vec3::ZERO,
        50.0,
    ));
    s
}

#[test]
fn a_pane_in_front_of_every_opaque_surface_a_light_reaches_is_still_lit_by_it() {
    let mut r = HeadlessRenderer::new(&gpu());
    let centre = (H / 2 * W + W / 2) as usize;
    let naive = settings(LightingMethod::DeferredNaive, Transparency::Sorted);
    let (dark, _, _) = render(&mut r, &light_only_the_pane_sees(false), naive);
    let (lit_naive, reference, _) = render(&mut r, &light_only_the_pane_sees(true), naive);
    // The light changes the pane only: the wall's pixels are the same.
    let corner = (2 * W + 2) as usize;
    assert_eq!(dark[corner], lit_naive[corner]);
    assert!(
        lit_naive[centre][0] > 2.0 * dark[centre][0] + 0.05,
        "pane {:?} vs unlit {:?}",
        lit_naive[centre],
        dark[centre]
    );
    for method in [
        LightingMethod::DeferredTiled,
        LightingMethod::DeferredClustered,
        LightingMethod::DeferredVolumes,
        LightingMethod::ForwardLists,
    ] {
        let mut s = settings(method, Transparency::Sorted);
        s.count_light_evaluations = true;
        let (hdr, img, stats) = render(&mut r, &light_only_the_pane_sees(true), s);
        save_image(&format!("transparency_lit_pane_{}", method.name()), &img);
        assert!(
            (hdr[centre][0] - lit_naive[centre][0]).abs() <= 2e-3 * lit_naive[centre][0],
            "{}: {:?} vs {:?}",
            method.name(),
            hdr[centre],
            lit_naive[centre]
        );
        assert!(
            max_channel_difference(&img, &reference) <= 2,
            "{}",
            method.name()
        );
        let evals = stats.transparency.light_evaluations.expect("counted");
        assert!(evals > 0 && stats.transparency.useful_light_evaluations.unwrap() > 0);
    }
}

fn max_channel_difference(a: &image::RgbaImage, b: &image::RgbaImage) -> u8 {
    a.pixels()
        .zip(b.pixels())
        .flat_map(|(p, q)| (0..3).map(move |k| p[k].abs_diff(q[k])))
        .max()
        .unwrap_or(0)
}

#[test]
fn the_glass_scenes_shade_their_panes_alike_whichever_opaque_method_ran() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes");
    let mut r = HeadlessRenderer::new(&gpu());
    for name in ["glass_crossing.gltf", "glass_arena_256.gltf"] {
        let scene = lamplight::scene::load_gltf(&dir.join(name)).expect("load");
        let (_, naive, stats) = render(
            &mut r,
            &scene,
            settings(LightingMethod::DeferredNaive, Transparency::Sorted),
        );
        assert!(
            stats.transparency.instances >= 3,
            "{name}: {:?}",
            stats.transparency
        );
        for method in [
            LightingMethod::ForwardNaive,
            LightingMethod::ForwardLists,
            LightingMethod::ForwardMultipass,
            LightingMethod::DeferredVolumes,
            LightingMethod::DeferredTiled,
            LightingMethod::DeferredClustered,
        ] {
            let (_, img, stats) = render(&mut r, &scene, settings(method, Transparency::Sorted));
            assert_eq!(stats.method, method.name());
            let d = max_channel_difference(&img, &naive);
            assert!(
                d <= 2,
                "{name}: {} differs from deferred-naive by {d}/255",
                method.name()
            );
        }
        // The comparison sees the crossing panes blended in another order.
        if name == "glass_crossing.gltf" {
            let (_, oit, _) = render(
                &mut r,
                &scene,
                settings(LightingMethod::DeferredNaive, Transparency::Oit),
            );
            assert!(max_channel_difference(&oit, &naive) > 2, "OIT looks sorted");
        }
    }
}

/// Two unlit panes crossing in an X over the sky, the red one's centre farther from
/// the camera; `which` selects red, blue or both.
fn crossing(red: bool, blue: bool) -> Scene {
    let mut s = Scene::default();
    let yaw = |deg: f32| Mat4::from_quat(Quat::from_rotation_y(deg.to_radians()));
    if red {
        add(
            &mut s,
            quad(2.0, 1.5),
            unlit_glass([0.9, 0.1, 0.1], 0.6),
            Mat4::from_translation(Vec3::new(-0.1, 0.0, -0.2)) * yaw(35.0),
        );
    }
    if blue {
        add(
            &mut s,
            quad(2.0, 1.5),
            unlit_glass([0.1, 0.2, 0.9], 0.5),
            Mat4::from_translation(Vec3::new(0.1, 0.0, 0.1)) * yaw(-35.0),
        );
    }
    s.cameras.push(camera_looking_at(
        Vec3::new(0.0, 0.3, 3.5),
        Vec3::ZERO,
        45.0,
    ));
    s
}

#[test]
fn crossing_panes_blend_in_per_object_order_sorted_and_within_the_two_orders_under_oit() {
    let mut r = HeadlessRenderer::new(&gpu());
    let s = settings(LightingMethod::DeferredNaive, Transparency::Sorted);
    let (sky, _, _) = render(&mut r, &crossing(false, false), s);
    let (red, _, _) = render(&mut r, &crossing(true, false), s);
    let (blue, _, _) = render(&mut r, &crossing(false, true), s);
    let (sorted, sorted_img, stats) = render(&mut r, &crossing(true, true), s);
    save_image("transparency_crossing_sorted", &sorted_img);
    assert_eq!(stats.transparency.draws, 2);
    let (red_a, blue_a) = (0.6f32, 0.5f32);
    // What one pane adds over what lies behind it, from its image alone (its colour as
    // the shading quantises it, times alpha): `pane - (1 - a) sky`.
    let over = |pane: &[f32; 3], a: f32, sky: &[f32; 3], under: &[f32; 3]| -> [f32; 3] {
        std::array::from_fn(|k| pane[k] - (1.0 - a) * sky[k] + (1.0 - a) * under[k])
    };
    // The documented order: the farther centre (red) first, blue over it, on every pixel.
    let mut both = 0;
    let mut blue_over_red = Vec::new();
    let mut red_over_blue = Vec::new();
    for i in 0..sky.len() {
        let (has_red, has_blue) = (red[i] != sky[i], blue[i] != sky[i]);
        both += (has_red && has_blue) as usize;
        let bor = if has_blue {
            over(&blue[i], blue_a, &sky[i], &red[i])
        } else {
            red[i]
        };
        let rob = if has_red {
            over(&red[i], red_a, &sky[i], &blue[i])
        } else {
            blue[i]
        };
        blue_over_red.push(bor);
        red_over_blue.push(rob);
    }
    assert!(both > 500, "the panes overlap on {both} pixels");
    let c = compare_bracket(&sorted, &blue_over_red, &blue_over_red, 3e-3, 2e-4);
    assert_eq!(c.failures, 0, "sorted is blue over red everywhere: {c:?}");
    let c = compare_bracket(&sorted, &red_over_blue, &red_over_blue, 3e-3, 2e-4);
    assert!(c.failures > both / 2, "and not red over blue: {c:?}");

    // The exact per-fragment order: the CPU reference composites along each ray.
    let frame = FrameData::from_scene(&crossing(true, true), W, H, s);
    let exact = lamplight::reference::render_reference(&frame, &Default::default(), false)
        .expect("reference")
        .pixels;
    let err = |img: &[[f32; 3]]| -> (f64, usize) {
        let mut sum = 0.0f64;
        let mut wrong = 0;
        for (a, e) in img.iter().zip(&exact) {
            let d = (0..3).map(|k| (a[k] - e[k]).abs()).fold(0.0f32, f32::max);
            sum += d as f64;
            wrong += (d > 0.02) as usize;
        }
        (sum / img.len() as f64, wrong)
    };
    let (sorted_mean, sorted_wrong) = err(&sorted);
    // Sorted is exact where blue is in front and wrong where red is.
    assert!(
        sorted_wrong > both / 4 && sorted_wrong < both,
        "{sorted_wrong} of {both}"
    );

    let (oit, oit_img, stats) = render(
        &mut r,
        &crossing(true, true),
        settings(LightingMethod::DeferredNaive, Transparency::Oit),
    );
    save_image("transparency_crossing_oit", &oit_img);
    assert_eq!(stats.transparency.mode, "oit");
    let (oit_mean, _) = err(&oit);
    // OIT's error is bounded by the difference between the two orders (plus f16
    // rounding), pixel by pixel; edge pixels where ray and rasteriser disagree aside.
    let mut outside = 0;
    for i in 0..oit.len() {
        let spread = (0..3)
            .map(|k| (blue_over_red[i][k] - red_over_blue[i][k]).abs())
            .fold(0.0f32, f32::max);
        let e = (0..3)
            .map(|k| (oit[i][k] - exact[i][k]).abs())
            .fold(0.0f32, f32::max);
        outside += (e > spread + 0.01) as usize;
    }
    assert!(
        outside <= oit.len() / 200,
        "{outside} pixels outside the bound"
    );
    eprintln!(
        "crossing panes, mean max-channel error against the exact order: sorted {sorted_mean:.5}, \
         oit {oit_mean:.5} ({both} overlapping pixels)"
    );
}

#[test]
fn a_thousand_small_quads_are_a_handful_of_draws_without_pipeline_switches() {
    let mut r = HeadlessRenderer::new(&gpu());
    for materials in [1usize, 2] {
        let mut s = wall_scene(None);
        let mesh = s.assets.add_mesh(quad(0.05, 0.05));
        let mats: Vec<_> = (0..materials)
            .map(|k| {
                s.assets
                    .add_material(glass([0.2 + 0.5 * k as f32, 0.5, 0.5], 0.5))
            })
            .collect();
        for k in 0..1000 {
            let (x, y) = ((k % 40) as f32, (k / 40) as f32);
            s.instances.push(lamplight::scene::SceneInstance {
                name: format!("quad{k}"),
                mesh,
                material: mats[k % materials],
                world: Mat4::from_translation(Vec3::new(-1.0 + 0.05 * x, -0.6 + 0.05 * y, 0.5)),
            });
        }
        let (_, img, stats) = render(
            &mut r,
            &s,
            settings(LightingMethod::DeferredClustered, Transparency::Sorted),
        );
        let t = &stats.transparency;
        assert_eq!(t.instances, 1000, "{t:?}");
        assert_eq!(t.pipeline_switches, 0, "{t:?}");
        if materials == 1 {
            assert_eq!(
                t.draws, 1,
                "one mesh, one material: one instanced draw ({t:?})"
            );
            save_image("transparency_thousand_quads", &img);
        }
    }
}

/// [`render`] of `scene` with every light casting shadows.
fn render_shadowed(
    r: &mut HeadlessRenderer,
    scene: &Scene,
    s: ViewSettings,
) -> (Vec<[f32; 3]>, image::RgbaImage) {
    let mut frame = FrameData::from_scene(scene, W, H, s);
    for l in std::sync::Arc::make_mut(&mut frame.lights) {
        l.shadows = ShadowSettings::on(512);
    }
    r.keep_hdr(true);
    r.render(&frame).expect("render");
    (
        r.read_hdr().expect("hdr").pixels,
        r.read_image().expect("image"),
    )
}

#[test]
fn shadows_fall_on_a_pane_as_on_its_opaque_self_and_the_pane_casts_none() {
    let mut r = HeadlessRenderer::new(&gpu());
    let with_blocker = |pane: Option<Material>| {
        let mut s = wall_scene(pane);
        // A box between the light and the pane's upper right.
        add(
            &mut s,
            unit_box(),
            lit([0.5, 0.5, 0.5]),
            Mat4::from_translation(Vec3::new(0.5, 0.6, 1.1)) * Mat4::from_scale(Vec3::splat(0.35)),
        );
        s
    };
    let (colour, alpha) = ([0.3, 0.8, 0.4], 0.5);
    let opaque_pane = Material {
        alpha_mode: AlphaMode::Opaque,
        ..glass(colour, alpha)
    };
    for method in [
        LightingMethod::DeferredNaive,
        LightingMethod::DeferredClustered,
    ] {
        let s = settings(method, Transparency::Sorted);
        let (background, _) = render_shadowed(&mut r, &with_blocker(None), s);
        let (opaque, _) = render_shadowed(&mut r, &with_blocker(Some(opaque_pane.clone())), s);
        let (blended, img) = render_shadowed(&mut r, &with_blocker(Some(glass(colour, alpha))), s);
        save_image(
            &format!("transparency_shadowed_pane_{}", method.name()),
            &img,
        );
        let (unshadowed, _, _) = render(&mut r, &with_blocker(Some(glass(colour, alpha))), s);
        // Pane pixels, from unshadowed renders (the opaque pane shadows the wall): the
        // opaque pane's shading, shadow included, blended over the wall behind it, which
        // the blended pane does not shadow.
        let (plain_wall, _, _) = render(&mut r, &with_blocker(None), s);
        let (plain_pane, _, _) = render(&mut r, &with_blocker(Some(opaque_pane.clone())), s);
        let pane: Vec<bool> = plain_wall
            .iter()
            .zip(&plain_pane)
            .map(|(b, p)| b != p)
            .collect();
        let expected: Vec<[f32; 3]> = (0..background.len())
            .map(|i| {
                if pane[i] {
                    blend(alpha, &opaque[i], &background[i])
                } else {
                    background[i]
                }
            })
            .collect();
        let c = compare_bracket(&blended, &expected, &expected, 3e-3, 2e-4);
        assert_eq!(c.failures, 0, "{}: {c:?}", method.name());
        // The blocker's shadow does reach the pane: some pane pixels are darker with shadows.
        let darker = (0..blended.len())
            .filter(|&i| pane[i] && blended[i][1] < 0.8 * unshadowed[i][1])
            .count();
        assert!(
            darker > 50,
            "{}: {darker} shadowed pane pixels",
            method.name()
        );
    }
}
