//! The frame graph end to end: several views, frames in flight, GPU errors as typed
//! errors, sizes over the device's limits.

use lamplight::frame::{FrameData, LightingMethod, ViewSettings};
use lamplight::render::graph::pass::{FramePlan, Pass, PassContext};
use lamplight::render::graph::{InsertPoint, PassDecl, Resource};
use lamplight::render::readback::{offscreen_target, read_rgba8};
use lamplight::render::{GpuContext, HeadlessRenderer, RenderError, Renderer, ViewId};
use std::path::Path;

fn arena(lights: usize, w: u32, h: u32, settings: ViewSettings) -> FrameData {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("assets/scenes/arena_{lights}.gltf"));
    let scene = lamplight::scene::load_gltf(&path).unwrap();
    FrameData::from_scene(&scene, w, h, settings)
}

fn image(r: &mut HeadlessRenderer, f: &FrameData) -> image::RgbaImage {
    r.render(f).unwrap();
    r.read_image().unwrap()
}

#[test]
fn views_of_different_sizes_and_settings_do_not_disturb_each_other() {
    let ctx = GpuContext::headless().unwrap();
    let big = arena(64, 160, 90, ViewSettings::default());
    let small = arena(
        64,
        64,
        48,
        ViewSettings {
            lighting: LightingMethod::DeferredTiled,
            ..ViewSettings::default()
        },
    );
    // Each view alone, in a renderer of its own.
    let alone = [&big, &small].map(|f| image(&mut HeadlessRenderer::new(&ctx), f));
    // Both views through one renderer, interleaved over three frames.
    let format = lamplight::render::readback::OFFSCREEN_FORMAT;
    let mut r = Renderer::new(&ctx, format);
    let outs = [&big, &small].map(|f| offscreen_target(&ctx.device, f.view.width, f.view.height));
    for _ in 0..3 {
        let results = r.render_views(&[
            (ViewId(0), &big, &outs[0].view),
            (ViewId(7), &small, &outs[1].view),
        ]);
        for s in results {
            s.unwrap();
        }
    }
    for (k, out) in outs.iter().enumerate() {
        let img = read_rgba8(&ctx, &out.texture).unwrap();
        assert!(img == alone[k], "view {k} differs from rendering it alone");
    }
    let (w, h) = (small.view.width, small.view.height);
    let t = r.view_targets(ViewId(7)).unwrap();
    assert_eq!((t.width, t.height), (w, h));
    assert_eq!(r.view_targets(ViewId(0)).unwrap().width, 160);
    // A wrong view's image is not the right one's: the comparison can fail.
    assert!(
        alone[0]
            != image(
                &mut HeadlessRenderer::new(&ctx),
                &arena(0, 160, 90, ViewSettings::default())
            )
    );
}

#[test]
fn frames_in_flight_report_timings_late_and_render_the_same_image() {
    let ctx = GpuContext::headless().unwrap();
    let frame = arena(64, 128, 72, ViewSettings::default());
    let want = image(&mut HeadlessRenderer::new(&ctx), &frame);
    let mut r = HeadlessRenderer::new(&ctx);
    r.renderer.set_frames_in_flight(2);
    let stats: Vec<_> = (0..6).map(|_| r.render(&frame).unwrap()).collect();
    assert!(r.read_image().unwrap() == want);
    if ctx.timestamps {
        let late: Vec<_> = stats.iter().map(|s| s.timings_frames_late).collect();
        // Never the frame's own timings, never more than the ring allows.
        assert!(
            late.iter()
                .flatten()
                .all(|&l| (1..=lamplight::render::timing::RING as u64).contains(&l)),
            "{late:?}"
        );
        assert!(late.last().unwrap().is_some(), "{late:?}");
        let lit = stats.last().unwrap().pass("clustered_lighting").unwrap();
        assert!(lit.ms.is_some_and(|ms| ms > 0.0), "{lit:?}");
    }
}

#[test]
fn a_size_over_the_texture_limit_is_refused_by_name() {
    let ctx = GpuContext::headless().unwrap();
    let max = ctx.device.limits().max_texture_dimension_2d;
    let mut r = HeadlessRenderer::new(&ctx);
    let err = r
        .render(&arena(0, max + 1, 8, ViewSettings::default()))
        .unwrap_err();
    assert!(
        matches!(
            err,
            RenderError::TooLarge {
                limit: "max_texture_dimension_2d",
                ..
            }
        ),
        "{err}"
    );
    assert!(
        err.to_string().contains("max_texture_dimension_2d"),
        "{err}"
    );
    // The renderer is still usable afterwards.
    r.render(&arena(0, 16, 16, ViewSettings::default()))
        .unwrap();
}

#[test]
fn light_lists_past_the_storage_buffer_limit_fall_back_and_say_why() {
    let ctx = GpuContext::headless().unwrap();
    let limits = ctx.device.limits();
    let max = (limits.max_storage_buffer_binding_size as u64).min(limits.max_buffer_size);
    // Tiles of 16×16 pixels hold 1,024 two-byte entries each.
    let tiles = max / 2048 + 1;
    let w = 4096u32;
    let h = ((tiles / (w as u64 / 16) + 1) * 16) as u32;
    let mut r = HeadlessRenderer::new(&ctx);
    let stats = r
        .render(&arena(
            0,
            w,
            h,
            ViewSettings {
                lighting: LightingMethod::DeferredTiled,
                ..ViewSettings::default()
            },
        ))
        .unwrap();
    assert_eq!(stats.method, "deferred-naive", "{}", stats.method_reason);
    assert!(
        stats.method_reason.contains("storage buffer limit"),
        "{}",
        stats.method_reason
    );
}

/// A pass whose shader does not compile.
#[derive(Debug)]
struct Broken;

impl Pass for Broken {
    fn name(&self) -> &'static str {
        "broken"
    }

    fn declare(&self, _: &FramePlan<'_>) -> PassDecl {
        PassDecl::new()
            .reads([Resource::DISPLAY])
            .writes([Resource::DISPLAY])
    }

    fn record(&mut self, cx: &mut PassContext<'_>) {
        let _module = cx
            .device()
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("broken"),
                source: wgpu::ShaderSource::Wgsl("fn fs( -> {".into()),
            });
    }
}

#[test]
fn a_gpu_validation_error_is_a_typed_error_not_a_panic() {
    let ctx = GpuContext::headless().unwrap();
    let mut r = HeadlessRenderer::new(&ctx);
    r.renderer.add_pass(InsertPoint::End, Box::new(Broken));
    let err = r
        .render(&arena(0, 32, 32, ViewSettings::default()))
        .unwrap_err();
    assert!(matches!(err, RenderError::Validation(_)), "{err}");
    assert!(err.to_string().contains("broken"), "{err}");
}

#[test]
fn only_frames_that_use_hdr_hold_an_hdr_target() {
    let ctx = GpuContext::headless().unwrap();
    let frame = arena(64, 64, 48, ViewSettings::default());
    let hdr_bytes = 64 * 48 * 8;
    let mut r = HeadlessRenderer::new(&ctx);
    let fused = r.render(&frame).unwrap();
    // Albedo, normal + material, surface, depth: the lighting tonemaps into the output.
    let gbuffer = lamplight::render::gbuffer::BYTES_PER_PIXEL as u64;
    assert_eq!(fused.target_bytes, 64 * 48 * gbuffer, "{:?}", fused.passes);
    r.keep_hdr(true);
    let kept = r.render(&frame).unwrap();
    assert_eq!(kept.target_bytes, fused.target_bytes + hdr_bytes);
    r.keep_hdr(false);
    let again = r.render(&frame).unwrap();
    assert_eq!(again.target_bytes, fused.target_bytes);
    // Handed back to the pool, which keeps it a few frames for reuse.
    assert_eq!(again.pool_bytes, hdr_bytes);
    for _ in 0..lamplight::render::graph::TexturePool::KEEP_FRAMES + 1 {
        r.render(&frame).unwrap();
    }
    assert_eq!(r.render(&frame).unwrap().pool_bytes, 0);
}

#[test]
fn a_lost_device_is_a_typed_error() {
    let ctx = GpuContext::headless().unwrap();
    let mut r = HeadlessRenderer::new(&ctx);
    let frame = arena(0, 32, 32, ViewSettings::default());
    r.render(&frame).unwrap();
    ctx.device.destroy();
    let _ = ctx.device.poll(wgpu::PollType::Poll);
    let err = r.render(&frame).unwrap_err();
    assert!(matches!(err, RenderError::DeviceLost(_)), "{err}");
}
