//! Debug views, the ECS render path and degenerate sizes on the real driver.

mod common;

use common::*;
use lamplight::ecs::{RenderOutput, SceneApp};
use lamplight::frame::{DebugView, FrameData, LightingMethod, ViewSettings};
use lamplight::render::HeadlessRenderer;
use lamplight::scene::load_gltf;
use std::collections::HashSet;
use std::path::Path;

const W: u32 = 320;
const H: u32 = 180;

fn arena() -> lamplight::scene::Scene {
    load_gltf(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/arena_64.gltf")).unwrap()
}

fn render_view(
    r: &mut HeadlessRenderer,
    scene: &lamplight::scene::Scene,
    view: DebugView,
) -> image::RgbaImage {
    let frame = FrameData::from_scene(
        scene,
        W,
        H,
        ViewSettings {
            debug_view: view,
            lighting: LightingMethod::DeferredNaive,
            ..Default::default()
        },
    );
    let stats = r.render(&frame).unwrap();
    let lit = matches!(view, DebugView::Final | DebugView::LightHeatmap);
    let lighting = stats.pass("lighting").unwrap();
    assert_eq!(lighting.ran, lit, "{view:?}: {lighting:?}");
    assert_eq!(stats.pass("debug_view").unwrap().ran, !lit);
    let img = r.read_image().unwrap();
    save_image(&format!("view_{}", view.name()), &img);
    img
}

#[test]
fn every_debug_view_shows_its_channel() {
    let ctx = gpu();
    let scene = arena();
    let mut r = HeadlessRenderer::new(&ctx);
    let images: Vec<_> = DebugView::ALL
        .iter()
        .map(|&v| (v, render_view(&mut r, &scene, v)))
        .collect();
    for (i, (va, a)) in images.iter().enumerate() {
        for (vb, b) in &images[i + 1..] {
            let differing = a.pixels().zip(b.pixels()).filter(|(p, q)| p != q).count();
            assert!(
                differing > (W * H / 4) as usize,
                "{va:?} and {vb:?} look the same"
            );
        }
    }
    let get = |v: DebugView| &images.iter().find(|(w, _)| *w == v).unwrap().1;

    // Material IDs: the 8 arena materials show as 8 distinct false colours (+ black sky).
    let colours: HashSet<[u8; 4]> = get(DebugView::MaterialId).pixels().map(|p| p.0).collect();
    assert!(
        (9..=12).contains(&colours.len()),
        "{} material colours",
        colours.len()
    );

    // Normals: the floor (bottom centre) faces +Y, encoded as (0.5, 1, 0.5).
    let floor = get(DebugView::Normal).get_pixel(W / 2, H - 3);
    assert!(
        (floor[0] as i32 - 128).abs() <= 3 && floor[1] >= 252 && (floor[2] as i32 - 128).abs() <= 3,
        "floor normal {floor:?}"
    );

    // Depth: nearer is brighter; the sky is black.
    let depth = get(DebugView::Depth);
    assert!(depth.get_pixel(W / 2, H - 3)[0] > depth.get_pixel(W / 2, H / 2 - 10)[0]);
    assert_eq!(depth.get_pixel(W / 2, 2)[0], 0);

    // Albedo of the floor is the material's base colour (0.8 linear = 231 sRGB).
    let albedo = get(DebugView::Albedo).get_pixel(W / 2, H - 3);
    assert!(
        (albedo[0] as i32 - 231).abs() <= 2,
        "floor albedo {albedo:?}"
    );
}

#[test]
fn ecs_path_matches_the_plain_frame_and_static_frames_upload_nothing() {
    let ctx = gpu();
    let scene = arena();
    let mut app = SceneApp::new(&scene, W, H);
    app.set_output(RenderOutput::Headless(Box::new(HeadlessRenderer::new(
        &ctx,
    ))));
    app.update();
    let first = app.last_frame().stats.clone().unwrap();
    app.update();
    let second = app.last_frame().stats.clone().unwrap();
    assert!(first.upload_bytes > 100_000);
    assert_eq!(
        second.upload_bytes,
        size_of::<lamplight::render::gpu_types::ViewUniform>() as u64,
        "a static scene re-uploads only the view"
    );
    assert_eq!(app.ecs_stats().instances_updated, 0);
    let ecs_img = match app.output_mut().as_deref() {
        Some(RenderOutput::Headless(r)) => r.read_image().unwrap(),
        _ => unreachable!(),
    };
    let mut plain = HeadlessRenderer::new(&ctx);
    let plain_img = render_view(&mut plain, &scene, DebugView::Final);
    // Same image up to silhouette pixels moved by the TRS round trip of ECS transforms.
    let differing = ecs_img
        .pixels()
        .zip(plain_img.pixels())
        .filter(|(p, q)| p.0.iter().zip(q.0.iter()).any(|(a, b)| a.abs_diff(*b) > 2))
        .count();
    assert!(
        differing < (W * H / 500) as usize,
        "{differing} pixels differ between the ECS and plain paths"
    );
}

#[test]
fn zero_sized_output_skips_every_pass_without_crashing() {
    let ctx = gpu();
    let scene = arena();
    let mut app = SceneApp::new(&scene, W, H);
    app.set_output(RenderOutput::Headless(Box::new(HeadlessRenderer::new(
        &ctx,
    ))));
    app.update();
    app.resize(0, 0);
    app.update();
    let stats = app.last_frame().stats.clone().unwrap();
    assert!(
        stats
            .passes
            .iter()
            .all(|p| !p.ran && p.reason.as_deref().unwrap().contains("zero-sized")),
        "{:?}",
        stats.passes
    );
    app.resize(W / 2, H / 2);
    app.update();
    let stats = app.last_frame().stats.clone().unwrap();
    assert_eq!((stats.width, stats.height), (W / 2, H / 2));
    assert!(
        stats.pass("clustered_lighting").unwrap().ran,
        "auto picks clustered for the arena"
    );
}

#[test]
fn mirrored_instances_are_not_culled() {
    use glam::{Mat4, Vec3};
    use lamplight::scene::{LightKind, Material};
    let ctx = gpu();
    let light = LightKind::Point {
        color: Vec3::ONE,
        intensity: 30.0,
        range: 8.0,
        radius: 0.0,
    };
    let normal = plane_scene(
        Material::default(),
        light,
        Mat4::from_translation(Vec3::new(0.0, 1.5, 0.0)),
    );
    let mut mirrored = normal.clone();
    mirrored.instances[0].world = Mat4::from_scale(Vec3::new(1.0, 1.0, -1.0));
    let mut r = HeadlessRenderer::new(&ctx);
    let mut image = |s: &lamplight::scene::Scene| {
        r.render(&FrameData::from_scene(s, 64, 48, ViewSettings::default()))
            .unwrap();
        r.read_image().unwrap()
    };
    let (a, b) = (image(&normal), image(&mirrored));
    let centre = a.get_pixel(32, 24);
    assert!(centre[0] > 60, "the lit plane must be visible: {centre:?}");
    let worst = a
        .pixels()
        .zip(b.pixels())
        .map(|(p, q)| {
            p.0.iter()
                .zip(q.0.iter())
                .map(|(x, y)| x.abs_diff(*y))
                .max()
                .unwrap()
        })
        .max()
        .unwrap();
    assert!(
        worst <= 1,
        "a mirrored symmetric plane must look the same (worst {worst})"
    );
}

/// An output format without sRGB encoding (a window surface may be one): the shaders
/// encode instead (the `ENCODE_SRGB` pipeline constant), in the lighting pass that
/// writes the output, the tonemap pass and the debug views alike. Without the encoding
/// the image would come out linear, far darker.
#[test]
fn a_linear_output_format_gets_the_same_image() {
    use lamplight::render::readback::read_rgba8;
    use lamplight::render::targets::Target;
    let ctx = gpu();
    let scene = arena();
    let mut srgb = HeadlessRenderer::new(&ctx);
    let format = wgpu::TextureFormat::Rgba8Unorm;
    let mut linear = lamplight::render::Renderer::new(&ctx, format);
    let usage = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC;
    let target = Target::new(&ctx.device, "linear output", format, W, H, usage);
    for (view, keep_hdr) in [
        (DebugView::Final, false),
        (DebugView::Final, true),
        (DebugView::Albedo, false),
    ] {
        let frame = FrameData::from_scene(
            &scene,
            W,
            H,
            ViewSettings {
                debug_view: view,
                lighting: LightingMethod::DeferredClustered,
                ..Default::default()
            },
        );
        srgb.keep_hdr(keep_hdr);
        linear.set_keep_hdr(keep_hdr);
        srgb.render(&frame).unwrap();
        let stats = linear.render(&frame, &target.view).unwrap();
        assert_eq!(
            stats.pass("tonemap").unwrap().ran,
            keep_hdr && view == DebugView::Final
        );
        let a = srgb.read_image().unwrap();
        let b = read_rgba8(&ctx, &target.texture).unwrap();
        let max = a
            .as_raw()
            .iter()
            .zip(b.as_raw())
            .map(|(x, y)| x.abs_diff(*y))
            .max()
            .unwrap();
        // The driver's sRGB encoding and the shader's may round a value apart.
        assert!(
            max <= 1,
            "{view:?} (keep HDR {keep_hdr}): channels differ by {max}/255"
        );
        let mean = |img: &image::RgbaImage| {
            img.as_raw().iter().map(|&c| c as f64).sum::<f64>() / img.as_raw().len() as f64
        };
        assert!(mean(&b) > 20.0, "{view:?}: a dark image");
    }
}

/// Software drivers free and re-fault their binned scene every frame unless glibc keeps
/// freed memory (`render::context::retain_freed_memory`); GPU drivers leave it alone.
#[test]
fn cpu_adapters_keep_freed_memory() {
    let ctx = gpu();
    let cpu = ctx.adapter.get_info().device_type == wgpu::DeviceType::Cpu;
    let glibc = cfg!(all(target_os = "linux", target_env = "gnu"));
    assert_eq!(ctx.retains_freed_memory, cpu && glibc);
}
