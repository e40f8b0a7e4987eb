//! Determinism on the real driver: the same frame rendered twice is bit-identical (output
//! and HDR radiance), and through the ECS the displayed frame does not depend on the
//! order its entities were spawned in (its HDR radiance only in the last bits, where
//! three or more lights are summed in another order).

mod common;

use common::*;
use lamplight::ecs::{RenderOutput, SceneApp};
use lamplight::frame::{FrameData, LightingMethod, ViewSettings};
use lamplight::render::HeadlessRenderer;
use lamplight::scene::{Scene, load_gltf};
use std::path::Path;

const W: u32 = 160;
const H: u32 = 96;

fn arena() -> Scene {
    load_gltf(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/arena_64.gltf")).unwrap()
}

fn hdr_bits(r: &HeadlessRenderer) -> Vec<u32> {
    r.read_hdr()
        .unwrap()
        .pixels
        .iter()
        .flat_map(|p| p.map(f32::to_bits))
        .collect()
}

#[test]
fn determinism_same_frame_twice_is_bit_identical() {
    let ctx = gpu();
    let scene = arena();
    for method in [
        LightingMethod::ForwardLists,
        LightingMethod::DeferredVolumes,
        LightingMethod::DeferredClustered,
    ] {
        let settings = ViewSettings {
            lighting: method,
            ..Default::default()
        };
        let frame = FrameData::from_scene(&scene, W, H, settings);
        let mut a = HeadlessRenderer::new(&ctx);
        a.keep_hdr(true);
        a.render(&frame).unwrap();
        let (img1, hdr1) = (a.read_image().unwrap(), hdr_bits(&a));
        // Again on the same renderer (everything cached), and on a fresh one.
        a.render(&frame).unwrap();
        let (img2, hdr2) = (a.read_image().unwrap(), hdr_bits(&a));
        let mut b = HeadlessRenderer::new(&ctx);
        b.keep_hdr(true);
        b.render(&frame).unwrap();
        let (img3, hdr3) = (b.read_image().unwrap(), hdr_bits(&b));
        assert!(img1.pixels().any(|p| p.0[..3] != [0, 0, 0]), "black image");
        assert_eq!(img1, img2, "{}: second frame differs", method.name());
        assert_eq!(img1, img3, "{}: fresh renderer differs", method.name());
        assert!(
            hdr1 == hdr2 && hdr1 == hdr3,
            "{}: HDR differs",
            method.name()
        );
    }
}

/// The arena through the ECS path with its instances and lights spawned in `order`.
fn render_ecs(
    ctx: &lamplight::render::GpuContext,
    scene: &Scene,
    method: LightingMethod,
) -> (image::RgbaImage, Vec<u32>) {
    let mut app = SceneApp::new(scene, W, H);
    app.set_view_settings(ViewSettings {
        lighting: method,
        ..app.view_settings()
    });
    let mut r = HeadlessRenderer::new(ctx);
    r.keep_hdr(true);
    app.set_output(RenderOutput::Headless(Box::new(r)));
    app.update();
    assert!(
        app.last_frame().error.is_none(),
        "{:?}",
        app.last_frame().error
    );
    match app.output_mut().as_deref() {
        Some(RenderOutput::Headless(r)) => (r.read_image().unwrap(), hdr_bits(r)),
        _ => unreachable!(),
    }
}

/// A deterministic shuffle (Fisher-Yates over SplitMix64).
fn shuffle<T>(v: &mut [T], seed: u64) {
    let mut rng = lamplight::fuzz::Rng::new(seed);
    for i in (1..v.len()).rev() {
        v.swap(i, rng.below(i + 1));
    }
}

/// The arena plus 24 lights whose ranges all cover the middle: every pixel there sums
/// many lights, where a different summation order would show in the low bits.
fn crowded_arena() -> Scene {
    let mut s = arena();
    for i in 0..24 {
        let a = i as f32 * 0.7;
        s.lights.push(lamplight::scene::SceneLight {
            name: format!("crowd{i}"),
            kind: lamplight::scene::LightKind::Point {
                color: glam::Vec3::new(1.0, 0.3 + 0.02 * i as f32, 0.9 - 0.03 * i as f32),
                intensity: 3.0 + i as f32 * 0.37,
                range: 40.0,
                radius: 0.0,
            },
            world: glam::Mat4::from_translation(glam::Vec3::new(
                a.cos() * 3.0,
                1.0 + 0.1 * i as f32,
                a.sin() * 3.0,
            )),
        });
    }
    s
}

#[test]
fn determinism_frame_does_not_depend_on_spawn_order() {
    let ctx = gpu();
    let scene = crowded_arena();
    let mut shuffled = scene.clone();
    shuffle(&mut shuffled.instances, 7);
    shuffle(&mut shuffled.lights, 8);
    assert!(
        shuffled
            .lights
            .iter()
            .zip(&scene.lights)
            .any(|(a, b)| a.world != b.world)
    );
    let mut reversed = scene.clone();
    reversed.instances.reverse();
    reversed.lights.reverse();
    for method in [
        LightingMethod::DeferredNaive,
        LightingMethod::DeferredClustered,
        LightingMethod::ForwardLists,
    ] {
        let (img, hdr) = render_ecs(&ctx, &scene, method);
        for (name, other) in [("shuffled", &shuffled), ("reversed", &reversed)] {
            let (img2, hdr2) = render_ecs(&ctx, other, method);
            let differing = img
                .pixels()
                .zip(img2.pixels())
                .filter(|(a, b)| a != b)
                .count();
            assert_eq!(
                differing,
                0,
                "{} {name}: {differing} pixels differ",
                method.name()
            );
            // Radiance sums the lights in table order, and f32 addition is not
            // associative: where three or more lights overlap, the order may move the
            // last bit of the f16 HDR target (one step: 2^-10 relative), never more.
            let mut hdr_diff = 0;
            for (a, b) in hdr.iter().zip(&hdr2) {
                let (a, b) = (f32::from_bits(*a), f32::from_bits(*b));
                if a != b {
                    hdr_diff += 1;
                    assert!(
                        (a - b).abs() <= a.abs().max(b.abs()) / 1024.0,
                        "{} {name}: {a} vs {b}",
                        method.name()
                    );
                }
            }
            assert!(
                hdr_diff * 1000 <= hdr.len(),
                "{} {name}: {hdr_diff} HDR channels differ",
                method.name()
            );
            eprintln!(
                "{} {name}: {hdr_diff} of {} HDR channels differ in the last bits",
                method.name(),
                hdr.len()
            );
        }
    }
}

/// The comparison above must see a change: moving one light changes the frame.
#[test]
fn determinism_comparison_sees_one_moved_light() {
    let ctx = gpu();
    let scene = arena();
    let mut moved = scene.clone();
    moved.lights[0].world =
        glam::Mat4::from_translation(glam::Vec3::new(0.0, 0.2, 0.0)) * moved.lights[0].world;
    let (_, a) = render_ecs(&ctx, &scene, LightingMethod::DeferredClustered);
    let (_, b) = render_ecs(&ctx, &moved, LightingMethod::DeferredClustered);
    assert_ne!(a, b);
}
