//! The HUD overlay pass: text appears in its box at the top left, the rest of the
//! image is untouched, and no text skips the pass.

use lamplight::frame::{FrameData, ViewSettings};
use lamplight::render::graph::InsertPoint;
use lamplight::render::passes::hud::{HudPass, HudText};
use lamplight::render::{GpuContext, HeadlessRenderer};

fn arena() -> FrameData {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/arena_64.gltf");
    let scene = lamplight::scene::load_gltf(&path).unwrap();
    FrameData::from_scene(&scene, 320, 180, ViewSettings::default())
}

#[test]
fn hud_text_is_drawn_in_its_box_and_nowhere_else() {
    let ctx = GpuContext::headless().unwrap();
    let frame = arena();
    let mut plain = HeadlessRenderer::new(&ctx);
    plain.render(&frame).unwrap();
    let want = plain.read_image().unwrap();

    let text = HudText::default();
    let mut r = HeadlessRenderer::new(&ctx);
    r.renderer
        .add_pass(InsertPoint::End, Box::new(HudPass::new(text.clone())));
    let stats = r.render(&frame).unwrap();
    assert!(
        !stats.pass("hud").unwrap().ran,
        "no text: the pass is skipped"
    );
    assert!(r.read_image().unwrap() == want);

    text.set(vec!["FRAME 12.5 MS".into(), "LIGHTS 1024".into()]);
    let stats = r.render(&frame).unwrap();
    assert!(stats.pass("hud").unwrap().ran);
    let got = r.read_image().unwrap();
    // The box: 12 px in, 13 columns x 2 rows of 9 x 17 cells, 5 px of padding.
    let (x0, y0, x1, y1) = (7, 7, 12 + 13 * 9 + 5, 12 + 2 * 17 + 5);
    let mut bright = 0;
    for (x, y, p) in got.enumerate_pixels() {
        let inside = x >= x0 && x < x1 && y >= y0 && y < y1;
        if !inside {
            assert_eq!(p, want.get_pixel(x, y), "outside the box at {x},{y}");
        } else if p[0] > 200 && p[1] > 180 {
            bright += 1;
        }
    }
    assert!(bright > 100, "text pixels in the box: {bright}");
    // The wrong text is a different image.
    text.set(vec!["FRAME 99.9 MS".into(), "LIGHTS 1".into()]);
    r.render(&frame).unwrap();
    assert!(r.read_image().unwrap() != got);
}
