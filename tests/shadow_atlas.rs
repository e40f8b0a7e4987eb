//! The shadow atlas (issue 24): its block allocator against a brute-force oracle, every
//! light of the arenas getting a map, per-light sizes with hysteresis, and caching and
//! resizing that never leave a stale map behind (real frames on the device).

mod common;

use common::{camera_looking_at, gpu, plane, unit_box};
use glam::{Mat4, Vec3};
use lamplight::frame::{FrameData, ShadowSettings, ViewSettings};
use lamplight::render::passes::shadows::{HYSTERESIS_FRAMES, ShadowPlanner, plan};
use lamplight::render::shadow_atlas::{AtlasAllocator, Block};
use lamplight::render::{HeadlessRenderer, ShadowMapState};
use lamplight::scene::{LightKind, Material, Scene, SceneInstance, SceneLight, load_gltf};
use std::path::Path;
use std::sync::Arc;

/// A deterministic generator (no dependency).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> u32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 33) as u32
    }
}

/// Whether an aligned `size`² square is free somewhere (brute force over every aligned
/// position of every page that may be opened).
fn fits_somewhere(used: &[Block], page: u32, pages: u32, size: u32) -> bool {
    (0..pages).any(|p| {
        (0..page / size).any(|by| {
            (0..page / size).any(|bx| {
                let b = Block {
                    page: p,
                    x: bx * size,
                    y: by * size,
                    size,
                };
                used.iter().all(|u| !u.overlaps(&b))
            })
        })
    })
}

fn check_invariants(a: &AtlasAllocator, used: &[Block]) {
    let page = a.page_size();
    for (i, b) in used.iter().enumerate() {
        assert!(b.size.is_power_of_two() && b.size >= a.min_size(), "{b:?}");
        assert!(b.x % b.size == 0 && b.y % b.size == 0, "unaligned {b:?}");
        assert!(
            b.x + b.size <= page && b.y + b.size <= page,
            "outside the page {b:?}"
        );
        assert!(b.page < a.pages() && a.pages() <= a.max_pages(), "{b:?}");
        for o in &used[i + 1..] {
            assert!(!b.overlaps(o), "{b:?} overlaps {o:?}");
        }
    }
    let texels: u64 = used.iter().map(|b| (b.size as u64).pow(2)).sum();
    assert_eq!(a.used_texels(), texels);
}

#[test]
fn the_allocator_matches_a_brute_force_oracle() {
    let (page, pages) = (1024, 2);
    let mut a = AtlasAllocator::new(page, 64, pages);
    let mut used: Vec<Block> = Vec::new();
    let mut rng = Lcg(7);
    let mut failures = 0;
    for step in 0..3000 {
        if rng.next() % 3 != 0 || used.is_empty() {
            // Sizes that are not powers of two too: they round up.
            let want = 40 + rng.next() % 600;
            let size = a.block_size(want).unwrap();
            assert!(size >= want && size.is_power_of_two());
            match a.allocate(want) {
                Some(b) => {
                    assert_eq!(b.size, size);
                    used.push(b);
                }
                None => {
                    failures += 1;
                    assert!(
                        !fits_somewhere(&used, page, pages, size),
                        "step {step}: refused {size}² though an aligned square is free"
                    );
                }
            }
        } else {
            let i = rng.next() as usize % used.len();
            a.free(used.swap_remove(i));
        }
        check_invariants(&a, &used);
    }
    assert!(failures > 0, "the sequence never filled the atlas");
    for b in used.drain(..) {
        a.free(b);
    }
    assert_eq!(a.used_texels(), 0);
    // Everything merged back: a whole page fits again, twice.
    assert!(a.allocate(page).is_some() && a.allocate(page).is_some());
    assert!(a.allocate(64).is_none(), "full: no panic, no block");
    assert_eq!(a.block_size(page + 1), None, "larger than a page");
}

/// The oracle itself fails when it should: a block overlapping another is caught.
#[test]
fn the_oracle_catches_overlap_and_a_wrongly_refused_block() {
    let a = Block {
        page: 0,
        x: 0,
        y: 0,
        size: 128,
    };
    let b = Block { x: 64, ..a };
    assert!(a.overlaps(&b) && !a.overlaps(&Block { x: 128, ..a }));
    let r = std::panic::catch_unwind(|| {
        let mut alloc = AtlasAllocator::new(256, 64, 1);
        let x = alloc.allocate(128).unwrap();
        check_invariants(&alloc, &[x, Block { x: 64, ..x }]);
    });
    assert!(r.is_err());
    assert!(fits_somewhere(&[a], 256, 1, 128) && !fits_somewhere(&[a], 128, 1, 128));
}

fn arena(n: u32, width: u32, height: u32) -> FrameData {
    let scene = load_gltf(Path::new(&format!("assets/scenes/arena_{n}.gltf"))).unwrap();
    let mut f = FrameData::from_scene(&scene, width, height, ViewSettings::default());
    for l in Arc::make_mut(&mut f.lights) {
        l.shadows = ShadowSettings::on(1024);
    }
    f
}

/// Every arena light whose volume is in view and holds a caster gets its maps.
fn assert_every_light_mapped(f: &FrameData, stats_asked: u32, shadowed: u32, skipped: &[String]) {
    assert_eq!(stats_asked, f.lights.len() as u32);
    assert!(
        skipped
            .iter()
            .all(|r| r.contains("outside the view") || r.contains("no shadow caster")),
        "{skipped:?}"
    );
    assert_eq!(shadowed + skipped.len() as u32, stats_asked);
    assert!(
        shadowed * 10 >= stats_asked * 9,
        "{shadowed} of {stats_asked}"
    );
}

#[test]
fn every_light_of_arena_64_gets_a_map_on_the_device() {
    let f = arena(64, 640, 360);
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    let stats = r.render(&f).unwrap();
    let a = &stats.shadow_atlas;
    let skipped: Vec<String> = stats
        .shadow_maps
        .iter()
        .filter(|m| m.map == "light")
        .map(|m| m.reason.clone().unwrap())
        .collect();
    assert_every_light_mapped(&f, a.lights_asked, a.lights_shadowed, &skipped);
    assert!(a.rendered > 0 && a.texels_used > 0 && a.pages >= 1, "{a:?}");
    assert_eq!(
        a.resolutions.values().sum::<u32>() as usize,
        stats
            .shadow_maps
            .iter()
            .filter(|m| m.map != "light")
            .count()
    );
    // Far lights get smaller maps than the near ones.
    assert!(a.resolutions.len() >= 2, "{:?}", a.resolutions);
    // Every drawn or reused map has a block inside its page.
    for m in stats
        .shadow_maps
        .iter()
        .filter(|m| m.state != ShadowMapState::Skipped)
    {
        let [_, x, y, s] = m.block.unwrap();
        assert!(x + s <= a.page_size && y + s <= a.page_size && m.resolution <= s);
    }
    // The next frame draws nothing: every map is kept.
    let again = r.render(&f).unwrap();
    assert_eq!(again.shadow_atlas.rendered, 0);
    assert_eq!(again.shadow_atlas.reused, a.rendered);
}

#[test]
fn every_light_of_arena_256_gets_a_map() {
    let f = arena(256, 1280, 720);
    let p = plan(&f, 8192, 256);
    let skipped: Vec<String> = p
        .skipped
        .iter()
        .map(|m| m.reason.clone().unwrap())
        .collect();
    assert_every_light_mapped(&f, p.atlas.lights_asked, p.atlas.lights_shadowed, &skipped);
    assert!(p.atlas.texels_used <= p.atlas.texels_capacity);
    // With a tiny atlas the lights get smaller blocks first, then the least important
    // are skipped with the reason; nothing panics.
    let mut small = f.clone();
    small.view.settings.shadows.atlas_page = 1024;
    small.view.settings.shadows.atlas_pages = 1;
    let p = plan(&small, 8192, 256);
    assert!(p.atlas.downscaled_levels > 0, "{:?}", p.atlas);
    assert!(p.atlas.lights_shadowed > 0);
    assert!(p.skipped.iter().any(|m| {
        m.reason
            .as_deref()
            .is_some_and(|r| r.contains("over capacity") && r.contains("no free block"))
    }));
    assert!(
        p.maps
            .iter()
            .all(|m| m.resolution == 64 || m.block.is_none())
    );
}

fn material() -> Material {
    Material {
        name: "m".into(),
        base_color: [0.8, 0.8, 0.8, 1.0],
        roughness: 0.8,
        ..Default::default()
    }
}

/// A floor and a box under a point light of range 5 at (0, 1.5, 0), seen from `eye`.
fn lamp_scene(eye: Vec3) -> Scene {
    let mut scene = Scene::default();
    let floor = scene.assets.add_mesh(plane(20.0));
    let cube = scene.assets.add_mesh(unit_box());
    let mat = scene.assets.add_material(material());
    scene.instances.push(SceneInstance {
        name: "floor".into(),
        mesh: floor,
        material: mat,
        world: Mat4::IDENTITY,
    });
    scene.instances.push(SceneInstance {
        name: "box".into(),
        mesh: cube,
        material: mat,
        world: Mat4::from_translation(Vec3::new(0.8, 0.5, 0.3)),
    });
    scene.lights.push(SceneLight {
        name: "lamp".into(),
        kind: LightKind::Point {
            color: Vec3::ONE,
            intensity: 40.0,
            range: 5.0,
            radius: 0.0,
        },
        world: Mat4::from_translation(Vec3::new(0.0, 1.5, 0.0)),
    });
    scene
        .cameras
        .push(camera_looking_at(eye, Vec3::new(0.0, 1.0, 0.0), 60.0));
    scene
}

const W: u32 = 160;
const H: u32 = 120;

/// The frame seen from `dist` m away, along a slanted line through the lamp.
fn lamp_frame(dist: f32) -> FrameData {
    let dir = Vec3::new(0.3, 0.5, 1.0).normalize();
    let scene = lamp_scene(Vec3::new(0.0, 1.5, 0.0) + dir * dist);
    let mut f = FrameData::from_scene(&scene, W, H, ViewSettings::default());
    Arc::make_mut(&mut f.lights)[0].shadows = ShadowSettings::on(1024);
    f
}

/// The distance at which the lamp's volume spans `2^log2_px` pixels on screen.
fn distance_for(log2_px: f32) -> f32 {
    let (r, px) = (5.0f32, 2f32.powf(log2_px));
    let tan_fov = 30f32.to_radians().tan();
    (r * r + (r * H as f32 / (px * tan_fov)).powi(2)).sqrt()
}

fn resolution(p: &lamplight::render::passes::shadows::ShadowPlan) -> u32 {
    p.maps
        .iter()
        .find(|m| m.block.is_some())
        .unwrap()
        .resolution
}

#[test]
fn a_light_hovering_at_a_size_threshold_keeps_its_size() {
    let mut planner = ShadowPlanner::new(8192, 256);
    // Wanted sizes 2^7.45 and 2^7.55 round to 128 and 256: flip every frame.
    let (a, b) = (
        lamp_frame(distance_for(7.45)),
        lamp_frame(distance_for(7.55)),
    );
    let mut sizes = Vec::new();
    // An odd count: it ends on `a`, with nothing pending.
    for k in 0..41 {
        sizes.push(resolution(&planner.plan(if k % 2 == 0 { &a } else { &b })));
    }
    assert!(
        sizes.windows(2).all(|w| w[0] == w[1]),
        "the size flipped: {sizes:?}"
    );
    // Staying one step off changes it after the hysteresis frames, not before.
    let start = sizes[0];
    let other = if start == 128 { &b } else { &a };
    let mut after = Vec::new();
    for _ in 0..HYSTERESIS_FRAMES + 1 {
        after.push(resolution(&planner.plan(other)));
    }
    let changed = after.iter().position(|&s| s != start);
    assert_eq!(
        changed,
        Some(HYSTERESIS_FRAMES as usize - 1),
        "{start} then {after:?}"
    );
    // Far more than one step off: at once.
    let far = lamp_frame(distance_for(4.0));
    assert_eq!(resolution(&planner.plan(&far)), 64);
    let near = lamp_frame(distance_for(9.9));
    assert_eq!(resolution(&planner.plan(&near)), 1024);
}

fn render(r: &mut HeadlessRenderer, f: &FrameData) -> (lamplight::render::FrameStats, Vec<f32>) {
    let s = r.render(f).unwrap();
    let img = r.read_hdr().unwrap();
    (s, img.pixels.iter().flatten().copied().collect())
}

/// Caching keeps a map exactly while nothing in it moved, and a light that changes size
/// or moves never shades with what its old block held: after any history the image is
/// the one a fresh renderer draws.
#[test]
fn resized_and_moved_maps_are_never_stale() {
    let ctx = gpu();
    let mut r = HeadlessRenderer::new(&ctx);
    r.keep_hdr(true);
    let near = lamp_frame(distance_for(8.5));
    let (s0, img_near) = render(&mut r, &near);
    assert!(s0.shadow_atlas.rendered > 0);
    let (s1, again) = render(&mut r, &near);
    assert_eq!(s1.shadow_atlas.rendered, 0, "nothing moved: every map kept");
    assert_eq!(again, img_near);

    // The camera backs off by far more than a step: smaller blocks at once, drawn anew.
    let mut far = lamp_frame(distance_for(6.0));
    let (s2, _) = render(&mut r, &far);
    assert!(
        s2.shadow_atlas.rendered > 0 && s2.shadow_atlas.reused == 0,
        "{:?}",
        s2.shadow_atlas
    );
    assert!(
        s2.shadow_maps
            .iter()
            .filter(|m| m.block.is_some())
            .all(|m| m.resolution == 64)
    );

    // The box moves: the maps that see it are drawn again, the shadow moves.
    let (_, before) = render(&mut r, &far);
    let inst = &mut Arc::make_mut(&mut far.instances)[1];
    let shift = Mat4::from_translation(Vec3::new(-1.4, 0.0, 0.0));
    inst.world = shift * inst.world;
    inst.bounds = inst.bounds.transformed(&shift);
    far.instances_generation += 1;
    let (s3, moved) = render(&mut r, &far);
    assert!(s3.shadow_atlas.rendered > 0, "{:?}", s3.shadow_maps);
    assert!(
        s3.shadow_maps
            .iter()
            .filter(|m| m.state == ShadowMapState::Rendered)
            .all(|m| m.reason.as_deref() == Some("the light or a caster in its volume moved"))
    );
    assert_ne!(moved, before, "the moved box's shadow moved");

    let mut fresh = HeadlessRenderer::new(&ctx);
    fresh.keep_hdr(true);
    let (_, expected) = render(&mut fresh, &far);
    assert_eq!(moved, expected, "the cached renderer matches a fresh one");
    // And the comparison can fail: a fresh renderer's image of the unmoved box differs.
    assert_ne!(before, expected);
}

/// The uniform shadow tables (`SHADOW_UBO`) against the storage tables on arena_256,
/// whose 1512 maps need all three uniform windows: with every lighting method the image
/// is the storage path's (up to a few channels of compiler rounding), and the stats say which path each frame took. A
/// map read from the wrong window (or the wrong rows of it) shadows some light with
/// another's map, which changes pixels.
#[test]
fn uniform_shadow_windows_shade_like_the_storage_tables() {
    use lamplight::frame::LightingMethod;
    let base = arena(256, 320, 180);
    let ctx = gpu();
    let mut uniform = HeadlessRenderer::new(&ctx);
    let mut storage = HeadlessRenderer::new(&ctx);
    storage.renderer.set_uniform_shadow_tables(false);
    for r in [&mut uniform, &mut storage] {
        r.keep_hdr(true);
    }
    let mut unshadowed = base.clone();
    for l in Arc::make_mut(&mut unshadowed.lights) {
        l.shadows = ShadowSettings::default();
    }
    for method in LightingMethod::ALL {
        if !lamplight::render::renderer::implemented(method) || method == LightingMethod::Auto {
            continue;
        }
        let mut f = base.clone();
        f.view.settings.lighting = method;
        let (su, a) = render(&mut uniform, &f);
        let (ss, b) = render(&mut storage, &f);
        let says = |s: &lamplight::render::FrameStats, what: &str| {
            s.shader_specialisations.iter().any(|l| l.contains(what))
        };
        assert!(
            says(&su, "SHADOW_UBO") && says(&su, "1512 maps' shadow entries in 3 uniform windows"),
            "{method:?}: {:?}",
            su.shader_specialisations
        );
        assert!(
            says(
                &ss,
                "storage shadow tables: uniform shadow tables turned off"
            ),
            "{method:?}: {:?}",
            ss.shader_specialisations
        );
        // The two paths are different shader variants, which the driver's compiler may
        // round differently, so a PCF tap right at a depth edge can flip: a handful of
        // channels may differ (CI saw 1 of 230400). A map read from the wrong window
        // changes thousands (4524 when the third window's maps were read from the first).
        let differ = a.iter().zip(&b).filter(|(x, y)| x != y).count();
        let max = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0f32, f32::max);
        assert!(
            differ <= a.len() / 10_000,
            "{method:?}: {differ} of {} channels differ from the storage path (largest {max})",
            a.len()
        );
        // Not vacuous: the shadows change the image.
        let mut u = unshadowed.clone();
        u.view.settings.lighting = method;
        let (_, plain) = render(&mut storage, &u);
        assert_ne!(plain, a, "{method:?}: the frame is shadowed");
    }
}
