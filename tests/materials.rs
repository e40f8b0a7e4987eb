//! glTF materials on the GPU (issue #17): each generated textured scene against the CPU
//! reference, and the same scene with its feature taken away, which must fail the bound.

mod common;

use common::*;
use lamplight::frame::{FrameData, ViewSettings};
use lamplight::reference::{Effects, ReferenceSettings, render_reference};
use lamplight::render::HeadlessRenderer;
use lamplight::scene::{AlphaMode, Scene, UvTransform, load_gltf};

/// FLIP mean a textured scene may differ from the reference by (issue #17).
const FLIP_BOUND: f64 = 0.05;
const W: u32 = 320;
const H: u32 = 180;

fn scene(name: &str) -> Scene {
    let path = format!("{}/assets/scenes/{name}.gltf", env!("CARGO_MANIFEST_DIR"));
    load_gltf(std::path::Path::new(&path)).unwrap()
}

fn frame(scene: &Scene) -> FrameData {
    FrameData::from_scene(scene, W, H, ViewSettings::default())
}

/// The FLIP mean of the GPU's HDR image of `test` against `truth`.
fn flip_against(
    r: &mut HeadlessRenderer,
    test: &FrameData,
    truth: &lamplight::hdr::HdrImage,
    name: &str,
) -> f64 {
    r.render(test).unwrap();
    save_image(name, &r.read_image().unwrap());
    let gpu = r.read_hdr().unwrap();
    assert!(
        gpu.pixels.iter().all(|p| p.iter().all(|c| c.is_finite())),
        "{name}: non-finite pixel"
    );
    lamplight::metrics::flip(
        &gpu,
        truth,
        test.view.settings.exposure.fixed_multiplier().unwrap(),
    )
    .unwrap()
    .mean
}

/// `jitter`: the reference box-filters each pixel (16 samples); without, it samples the
/// pixel centre as the GPU does (for scenes of thin silhouettes, whose edges would
/// otherwise dominate the error).
/// Scenes whose lights cast shadows (glTF extras) are compared with the reference's
/// exact shadows.
fn check(name: &str, jitter: bool, break_feature: impl Fn(&mut Scene)) {
    let scene = scene(name);
    let frame = frame(&scene);
    let truth = render_reference(
        &frame,
        &ReferenceSettings {
            spp: if jitter { 16 } else { 1 },
            pixel_jitter: jitter,
            effects: Effects {
                shadows: !scene.shadow_lights.is_empty(),
                ..Default::default()
            },
            ..Default::default()
        },
        false,
    )
    .unwrap();
    save_image(
        &format!("{name}_reference"),
        &truth.to_display(frame.view.settings.exposure.fixed_multiplier().unwrap()),
    );
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    r.keep_hdr(true);
    let flip = flip_against(&mut r, &frame, &truth, name);
    let mut broken = scene.clone();
    break_feature(&mut broken);
    let wrong = flip_against(
        &mut r,
        &self::frame(&broken),
        &truth,
        &format!("{name}_broken"),
    );
    eprintln!("{name}: FLIP mean {flip:.4} (without the feature {wrong:.4})");
    assert!(
        flip <= FLIP_BOUND,
        "{name}: FLIP mean {flip} against the reference"
    );
    assert!(
        wrong > FLIP_BOUND,
        "{name}: the image without the feature passed too ({wrong})"
    );
}

#[test]
fn normal_map_matches_the_reference() {
    check("textured_normal_plane", true, |s| {
        for m in &mut s.assets.materials {
            m.normal_texture = None;
        }
    });
}

#[test]
fn metallic_roughness_map_matches_the_reference() {
    check("textured_mr_checker", true, |s| {
        for m in &mut s.assets.materials {
            m.metallic_roughness_texture = None;
        }
    });
}

#[test]
fn double_sided_leaf_matches_the_reference() {
    check("textured_leaf", true, |s| {
        for m in &mut s.assets.materials {
            m.double_sided = false;
        }
    });
}

#[test]
fn texture_transform_matches_the_reference() {
    check("textured_transform", true, |s| {
        for m in &mut s.assets.materials {
            if let Some(t) = &mut m.base_color_texture {
                t.transform = UvTransform::default();
            }
        }
    });
}

#[test]
fn alpha_mask_matches_the_reference() {
    check("textured_alpha_fence", false, |s| {
        for m in &mut s.assets.materials {
            m.alpha_mode = AlphaMode::Opaque;
        }
    });
}

/// Forward and deferred shade textured surfaces the same: the forward passes quantise
/// what they evaluate exactly as the G-buffer stores it. The leaf is alpha-tested and
/// double-sided: forward passes must not write the depth of its holes.
#[test]
fn forward_and_deferred_agree_on_textured_materials() {
    agree("arena_textured_256");
    agree("textured_leaf");
}

fn agree(name: &str) {
    use lamplight::frame::LightingMethod;
    let scene = scene(name);
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let mut images = Vec::new();
    for method in [
        LightingMethod::DeferredNaive,
        LightingMethod::ForwardNaive,
        LightingMethod::ForwardMultipass,
        LightingMethod::DeferredClustered,
    ] {
        let f = FrameData::from_scene(
            &scene,
            W,
            H,
            ViewSettings {
                lighting: method,
                ..ViewSettings::default()
            },
        );
        r.render(&f).unwrap();
        images.push(r.read_image().unwrap());
    }
    for other in &images[1..] {
        let worst = images[0]
            .as_raw()
            .iter()
            .zip(other.as_raw())
            .map(|(a, b)| a.abs_diff(*b))
            .max()
            .unwrap();
        assert!(
            worst <= 2,
            "{name}: forward and deferred differ by {worst}/255"
        );
    }
    let lit = images[0]
        .pixels()
        .filter(|p| p[0] as u32 + p[1] as u32 + p[2] as u32 > 60)
        .count();
    assert!(
        lit > (W * H / 4) as usize,
        "the textured arena is dark ({lit} lit pixels)"
    );
}
