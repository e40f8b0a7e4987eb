//! A game's own pass through the frame graph (`examples/custom_pass.rs`): it changes
//! the pixels its effect covers and no others, and the graph reports it.

#[allow(dead_code)]
#[path = "../examples/custom_pass.rs"]
mod example;

use example::{DepthFog, arena_frame};
use lamplight::render::graph::InsertPoint;
use lamplight::render::readback::read_texture;
use lamplight::render::{GpuContext, HeadlessRenderer};

const W: u32 = 192;
const H: u32 = 108;

#[test]
fn depth_fog_changes_pixels_beyond_its_start_and_nowhere_else() {
    let ctx = GpuContext::headless().unwrap();
    let frame = arena_frame(W, H);
    let mut fused = HeadlessRenderer::new(&ctx);
    let fused_stats = fused.render(&frame).unwrap();
    // The same frame through the HDR target and the tonemap pass, as the fogged one.
    let mut plain = HeadlessRenderer::new(&ctx);
    plain.keep_hdr(true);
    plain.render(&frame).unwrap();
    let before = plain.read_image().unwrap();
    // View depth per pixel from the G-buffer (reverse-Z, infinite far: near / depth).
    let depth = read_texture(&ctx, &plain.renderer.targets().unwrap().depth.texture).unwrap();
    let near = frame.view.near;
    let dist: Vec<f32> = depth
        .chunks_exact(4)
        .map(|b| {
            let d = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
            if d > 0.0 { near / d } else { f32::INFINITY }
        })
        .collect();
    let mut finite: Vec<f32> = dist.iter().copied().filter(|d| d.is_finite()).collect();
    finite.sort_by(f32::total_cmp);
    let start = finite[finite.len() / 2];

    let mut fogged = HeadlessRenderer::new(&ctx);
    fogged.renderer.add_pass(
        InsertPoint::AfterLighting,
        Box::new(DepthFog::new(start, 0.5, [1.0, 0.0, 1.0])),
    );
    let stats = fogged.render(&frame).unwrap();
    let after = fogged.read_image().unwrap();
    assert!(stats.pass("depth_fog").unwrap().ran, "{:?}", stats.passes);
    // The fog reads HDR, so the lighting no longer tonemaps into the output itself.
    assert!(!fused_stats.pass("tonemap").unwrap().ran);
    assert!(stats.pass("tonemap").unwrap().ran, "{:?}", stats.passes);
    let dot = fogged.renderer.graph().unwrap().to_dot();
    assert!(dot.contains("\"depth_fog\" -> \"tonemap\""), "{dot}");

    let (mut near_same, mut near_all, mut far_changed, mut far_all) = (0, 0, 0, 0);
    for (i, (a, b)) in before.pixels().zip(after.pixels()).enumerate() {
        let d = dist[i];
        if d <= start || d.is_infinite() {
            near_all += 1;
            near_same += (a == b) as u32;
        } else if d > start * 1.5 {
            far_all += 1;
            far_changed += (a != b) as u32;
        }
    }
    assert!(near_all > 1000 && far_all > 500, "{near_all} {far_all}");
    assert_eq!(near_same, near_all, "pixels short of the fog changed");
    assert!(
        far_changed * 10 >= far_all * 9,
        "only {far_changed} of {far_all} fogged pixels changed"
    );
}

#[test]
fn a_pass_whose_output_nothing_reads_is_dropped_with_the_reason() {
    use lamplight::frame::DebugView;
    let ctx = GpuContext::headless().unwrap();
    let mut frame = arena_frame(64, 36);
    frame.view.settings.debug_view = DebugView::Albedo;
    let mut r = HeadlessRenderer::new(&ctx);
    r.renderer.add_pass(
        InsertPoint::AfterLighting,
        Box::new(DepthFog::new(1.0, 0.5, [1.0, 0.0, 1.0])),
    );
    let stats = r.render(&frame).unwrap();
    let fog = stats.pass("depth_fog").unwrap();
    assert!(!fog.ran);
    assert!(
        fog.reason
            .as_deref()
            .unwrap()
            .contains("replaces the lit image"),
        "{fog:?}"
    );
}

#[test]
fn chained_passes_on_hdr_share_two_textures_and_leave_the_image_alone() {
    let ctx = GpuContext::headless().unwrap();
    let frame = arena_frame(W, H);
    let mut plain = HeadlessRenderer::new(&ctx);
    plain.keep_hdr(true);
    plain.render(&frame).unwrap();
    let want = plain.read_image().unwrap();
    let before = plain.renderer.textures_created();
    // Three fog passes of zero density: each reads HDR and writes it unchanged.
    let mut r = HeadlessRenderer::new(&ctx);
    for _ in 0..3 {
        r.renderer.add_pass(
            InsertPoint::AfterLighting,
            Box::new(DepthFog::new(0.0, 0.0, [1.0, 0.0, 1.0])),
        );
    }
    let stats = r.render(&frame).unwrap();
    assert_eq!(
        stats
            .passes
            .iter()
            .filter(|p| p.name == "depth_fog")
            .count(),
        1,
        "one entry per name"
    );
    assert!(r.read_image().unwrap() == want);
    // The G-buffer (3), the HDR target and one second HDR texture that the three
    // passes hand back and forth: the same count as the plain frame plus one.
    assert_eq!(r.renderer.textures_created(), before + 1);
    r.render(&frame).unwrap();
    assert_eq!(
        r.renderer.textures_created(),
        before + 1,
        "reused across frames"
    );
}
