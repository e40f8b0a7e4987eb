//! Per-object light lists against a brute-force objects × lights loop over the same
//! predicate, incremental updates against rebuilds, and the predicate against shading.

use glam::Vec3;
use lamplight::frame::{LightData, LightType};
use lamplight::lights::{
    LightListBuilder, LightShape, ListMismatch, ObjectLightLists, force_baseline_simd,
    light_touches_aabb,
};
use lamplight::math::Aabb;
use lamplight::shading::light_incidence;

/// SplitMix64: small, seeded, reproducible.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn f(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.f()
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }

    fn vec(&mut self, lo: Vec3, hi: Vec3) -> Vec3 {
        Vec3::new(
            self.range(lo.x, hi.x),
            self.range(lo.y, hi.y),
            self.range(lo.z, hi.z),
        )
    }

    fn unit(&mut self) -> Vec3 {
        loop {
            let v = self.vec(Vec3::splat(-1.0), Vec3::ONE);
            if let Some(u) = v.try_normalize().filter(|_| v.length_squared() <= 1.0) {
                return u;
            }
        }
    }
}

const HALF: f32 = 40.0;

fn boxed(center: Vec3, half: Vec3) -> Aabb {
    Aabb {
        min: center - half,
        max: center + half,
    }
}

/// Mostly ordinary boxes on and above a ground, plus huge, flat, point-like, empty,
/// far-away and non-finite ones.
fn random_object(rng: &mut Rng) -> Aabb {
    let ground = |rng: &mut Rng| rng.vec(Vec3::new(-HALF, 0.0, -HALF), Vec3::new(HALF, 8.0, HALF));
    match rng.below(40) {
        0 => boxed(ground(rng), Vec3::new(200.0, 0.1, 200.0)), // a floor
        1 => boxed(ground(rng), Vec3::splat(rng.range(10.0, 60.0))), // a building
        2 => {
            let p = ground(rng);
            Aabb { min: p, max: p } // a point
        }
        3 => {
            let mut b = boxed(ground(rng), rng.vec(Vec3::splat(0.1), Vec3::splat(3.0)));
            b.max.y = b.min.y; // flat
            b
        }
        4 => Aabb::EMPTY,
        5 => boxed(ground(rng), Vec3::new(1.0, -0.5, 1.0)), // inverted, so empty
        6 => boxed(Vec3::splat(1e7), Vec3::ONE),            // far away
        7 => boxed(Vec3::new(0.0, 1e16, 0.0), Vec3::ONE),   // beyond the grid's reach
        8 => Aabb {
            min: Vec3::NEG_INFINITY,
            max: Vec3::INFINITY,
        },
        9 => Aabb {
            min: Vec3::new(f32::NAN, 0.0, 0.0),
            max: Vec3::ONE,
        },
        10 => boxed(ground(rng), Vec3::splat(1e9)), // enormous
        _ => {
            let size = rng.range(0.2, 3.0);
            boxed(ground(rng), rng.vec(Vec3::splat(0.05), Vec3::splat(size)))
        }
    }
}

fn light(ty: LightType, position: Vec3, direction: Vec3, range: f32, outer_deg: f32) -> LightData {
    let outer = outer_deg.to_radians();
    LightData {
        ty,
        position,
        direction,
        radiance: Vec3::splat(10.0),
        range,
        cos_inner: (0.5 * outer).cos(),
        cos_outer: if ty == LightType::Spot {
            outer.cos()
        } else {
            -1.0
        },
        radius: 0.0,
        shadows: Default::default(),
        baked: false,
    }
}

/// Point and spot lights of many ranges and angles (grazing the ground, inside objects,
/// range 0, huge, infinite, negative), a few directional lights and odd cases.
fn random_light(rng: &mut Rng, objects: &[Aabb]) -> LightData {
    let position = match rng.below(6) {
        // Inside (or on the surface of) some ordinary object.
        0 => {
            let b = objects[rng.below(objects.len())];
            if b.is_empty() || !b.min.is_finite() || !b.max.is_finite() || b.max.y > 1e6 {
                Vec3::ZERO
            } else {
                b.min + (b.max - b.min) * rng.vec(Vec3::ZERO, Vec3::ONE)
            }
        }
        // Just above the ground.
        1 => rng.vec(Vec3::new(-HALF, 0.0, -HALF), Vec3::new(HALF, 0.05, HALF)),
        _ => rng.vec(
            Vec3::new(-HALF - 5.0, -2.0, -HALF - 5.0),
            Vec3::new(HALF + 5.0, 12.0, HALF + 5.0),
        ),
    };
    let range = match rng.below(20) {
        0 => 0.0,
        1 => rng.range(1e3, 1e5),
        2 => f32::INFINITY,
        3 => -1.0,
        4 => rng.range(0.0, 0.2),
        _ => rng.range(0.5, 12.0),
    };
    match rng.below(12) {
        0 => light(LightType::Directional, position, rng.unit(), range, 0.0),
        1..=5 => {
            // Some cones run along the ground (grazing the tops and sides of boxes).
            let direction = if rng.below(3) == 0 {
                let a = rng.range(0.0, std::f32::consts::TAU);
                Vec3::new(a.cos(), rng.range(-0.02, 0.02), a.sin()).normalize()
            } else {
                rng.unit()
            };
            let outer = match rng.below(6) {
                0 => rng.range(0.1, 2.0),
                1 => 90.0,
                2 => rng.range(44.0, 46.0),
                _ => rng.range(2.0, 89.0),
            };
            let mut l = light(LightType::Spot, position, direction, range, outer);
            match rng.below(40) {
                0 => l.cos_outer = -0.3, // wider than a hemisphere
                1 => l.direction = Vec3::ZERO,
                2 => l.cos_outer = f32::NAN,
                3 => l.cos_outer = 1.0,
                _ => {}
            }
            l
        }
        6 if rng.below(4) == 0 => {
            let mut l = light(LightType::Point, position, Vec3::NEG_Z, range, 0.0);
            l.position.x = f32::NAN;
            l
        }
        _ => light(LightType::Point, position, Vec3::NEG_Z, range, 0.0),
    }
}

fn scene(seed: u64, objects: usize, lights: usize) -> (Vec<Aabb>, Vec<LightData>) {
    let mut rng = Rng(seed);
    let boxes: Vec<Aabb> = (0..objects).map(|_| random_object(&mut rng)).collect();
    let lights = (0..lights)
        .map(|_| random_light(&mut rng, &boxes))
        .collect();
    (boxes, lights)
}

/// The oracle: every object against every light.
fn brute(objects: &[Aabb], lights: &[LightData]) -> ObjectLightLists {
    ObjectLightLists::from_lists(
        objects.iter().map(|b| {
            (0..lights.len() as u32).filter(|&l| light_touches_aabb(&lights[l as usize], b))
        }),
    )
}

#[track_caller]
fn assert_same(actual: &ObjectLightLists, expected: &ObjectLightLists, what: &str) {
    if let Some(m) = actual.first_mismatch(expected) {
        panic!("{what}: {m}");
    }
    assert_eq!(actual, expected, "{what}");
}

#[test]
fn rebuild_matches_brute_force_on_random_scenes() {
    let mut entries = 0;
    for seed in 0..12 {
        let (objects, lights) = scene(seed, 700, 300);
        let expected = brute(&objects, &lights);
        let mut builder = LightListBuilder::new();
        let lists = builder.rebuild(&objects, &lights).clone();
        assert_same(&lists, &expected, &format!("seed {seed}"));
        assert_same(
            &ObjectLightLists::brute_force(&objects, &lights),
            &expected,
            "library brute force",
        );
        assert!(builder.stats().full_rebuild);
        entries += lists.lights().len();
    }
    assert!(entries > 10_000, "the scenes are not trivially empty");
}

/// The SSE2 path (the x86-64 baseline) gives the same lists as the wider one the CPU may
/// have, and as the oracle. (Other tests run meanwhile may use either; both are exact.)
#[test]
fn baseline_simd_matches_brute_force() {
    force_baseline_simd(true);
    for seed in 20..24 {
        let (objects, lights) = scene(seed, 600, 250);
        let lists = LightListBuilder::new().rebuild(&objects, &lights).clone();
        assert_same(&lists, &brute(&objects, &lights), &format!("seed {seed}"));
    }
    check_updates(1.0, 0.05, 0.05, 50);
    force_baseline_simd(false);
}

#[test]
fn any_tile_size_gives_the_same_lists() {
    let (objects, lights) = scene(99, 600, 250);
    let expected = brute(&objects, &lights);
    for cell in [1e-3, 0.05, 0.7, 3.0, 25.0, 1e4] {
        let mut builder = LightListBuilder::with_tile_size(cell);
        assert_same(
            builder.rebuild(&objects, &lights),
            &expected,
            &format!("tile {cell}"),
        );
    }
}

#[test]
fn corner_cases_match_brute_force() {
    // No objects, no lights, only directional lights, only huge lights.
    let (objects, lights) = scene(5, 200, 80);
    let sun = light(LightType::Directional, Vec3::ZERO, Vec3::NEG_Y, 0.0, 0.0);
    let huge = light(LightType::Point, Vec3::ONE, Vec3::NEG_Z, 1e30, 0.0);
    let cases: [(&[Aabb], Vec<LightData>); 5] = [
        (&[], lights.clone()),
        (&objects, vec![]),
        (&objects, vec![sun; 3]),
        (&objects, vec![huge, sun]),
        (&objects[..1], lights.clone()),
    ];
    for (i, (objects, lights)) in cases.iter().enumerate() {
        let mut builder = LightListBuilder::new();
        assert_same(
            builder.rebuild(objects, lights),
            &brute(objects, lights),
            &format!("case {i}"),
        );
    }
}

/// Moves some of `objects` and `lights` (jitter, teleport, turn, resize, reshape), and
/// returns the indices it touched, including a few it left as they were.
fn perturb(
    rng: &mut Rng,
    objects: &mut [Aabb],
    lights: &mut [LightData],
    object_fraction: f32,
    light_fraction: f32,
) -> (Vec<u32>, Vec<u32>) {
    let mut moved_objects = Vec::new();
    for (i, b) in objects.iter_mut().enumerate() {
        if rng.f() >= object_fraction {
            continue;
        }
        moved_objects.push(i as u32);
        match rng.below(5) {
            0 => {} // listed but unchanged
            1 => *b = random_object(rng),
            _ if !b.is_empty() && b.min.is_finite() && b.max.is_finite() => {
                let d = rng.vec(Vec3::splat(-1.5), Vec3::splat(1.5));
                *b = Aabb {
                    min: b.min + d,
                    max: b.max + d,
                };
            }
            _ => *b = random_object(rng),
        }
    }
    let mut moved_lights = Vec::new();
    for (i, l) in lights.iter_mut().enumerate() {
        if rng.f() >= light_fraction {
            continue;
        }
        moved_lights.push(i as u32);
        match rng.below(8) {
            0 => {}                 // listed but unchanged
            1 => l.radiance *= 2.0, // changes no volume
            2 => l.direction = (l.direction + rng.unit() * 0.3).normalize_or(Vec3::X),
            3 => l.range = rng.range(0.0, 15.0),
            4 if l.ty == LightType::Spot => l.cos_outer = rng.range(0.0, 1.0),
            _ => l.position += rng.vec(Vec3::splat(-2.0), Vec3::splat(2.0)),
        }
    }
    // Duplicates and out-of-range indices are ignored.
    if let Some(&o) = moved_objects.first() {
        moved_objects.push(o);
    }
    moved_objects.push(u32::MAX);
    (moved_objects, moved_lights)
}

fn check_updates(rebuild_fraction: f32, object_fraction: f32, light_fraction: f32, seed: u64) {
    let mut rng = Rng(seed ^ 0xabcdef);
    let (mut objects, mut lights) = scene(seed, 800, 300);
    let mut builder = LightListBuilder::new();
    builder.set_rebuild_fraction(rebuild_fraction);
    builder.rebuild(&objects, &lights);
    for frame in 0..8 {
        let (mut mo, mut ml) = perturb(
            &mut rng,
            &mut objects,
            &mut lights,
            object_fraction,
            light_fraction,
        );
        // Now and then objects and lights come and go (the ECS swap-removes).
        match frame % 4 {
            1 => {
                for _ in 0..5 {
                    objects.push(random_object(&mut rng));
                }
                lights.push(random_light(&mut rng, &objects));
            }
            2 => {
                let i = rng.below(objects.len());
                objects.swap_remove(i);
                mo.push(i as u32);
                let l = rng.below(lights.len());
                lights.swap_remove(l);
                ml.push(l as u32);
            }
            3 => {
                objects.truncate(objects.len() - 3);
                lights.truncate(lights.len() - 2);
            }
            _ => {}
        }
        let before = builder.generation();
        let updated = builder.update(&objects, &lights, &mo, &ml).clone();
        let what = format!("seed {seed}, frame {frame}, fraction {rebuild_fraction}");
        assert_same(&updated, &brute(&objects, &lights), &what);
        assert_same(
            &updated,
            LightListBuilder::new().rebuild(&objects, &lights),
            &what,
        );
        assert!(builder.generation() > before, "{what}");
    }
}

#[test]
fn incremental_updates_equal_rebuilds() {
    for seed in 0..4 {
        // Never falls back to a rebuild: the incremental path for few and many moves.
        check_updates(1.0, 0.05, 0.05, seed);
        check_updates(1.0, 0.5, 0.6, seed + 10);
        check_updates(1.0, 0.0, 0.1, seed + 20);
        check_updates(1.0, 0.1, 0.0, seed + 30);
        // The default threshold, which rebuilds when much moved.
        check_updates(0.3, 0.6, 0.6, seed + 40);
    }
}

#[test]
fn incremental_update_patches_only_what_moved() {
    let (mut objects, mut lights) = scene(7, 800, 300);
    let mut builder = LightListBuilder::new();
    builder.set_rebuild_fraction(1.0);
    let first = builder.rebuild(&objects, &lights).clone();
    let generation = builder.generation();

    // Nothing changed, although everything is listed: no work, same lists, same generation.
    let all_objects: Vec<u32> = (0..objects.len() as u32).collect();
    let all_lights: Vec<u32> = (0..lights.len() as u32).collect();
    for _ in 0..2 {
        builder.update(&objects, &lights, &all_objects, &all_lights);
        assert_eq!(builder.stats().lists_rewritten, 0);
        assert!(!builder.stats().full_rebuild);
        assert_eq!(builder.generation(), generation);
        assert_same(builder.lists(), &first, "unchanged");
    }
    // Recolouring a light or rotating a sun changes no volume.
    let sun = lights
        .iter()
        .position(|l| l.ty == LightType::Directional)
        .expect("the scene has a directional light");
    lights[sun].direction = Vec3::X;
    lights[0].radiance = Vec3::ONE;
    builder.update(&objects, &lights, &[], &[0, sun as u32]);
    assert_eq!(builder.stats().lists_rewritten, 0);

    // One small point light moved: only the objects near its old and new places.
    let l = lights
        .iter()
        .position(|l| {
            l.ty == LightType::Point && l.range > 1.0 && l.range < 10.0 && l.position.is_finite()
        })
        .unwrap();
    lights[l].position += Vec3::new(3.0, 0.0, 0.0);
    builder.update(&objects, &lights, &[], &[l as u32]);
    let stats = builder.stats();
    assert_eq!((stats.changed_lights, stats.moved_objects), (1, 0));
    assert!(
        stats.lists_rewritten > 0 && stats.lists_rewritten < objects.len() / 4,
        "{stats:?}"
    );
    assert_same(builder.lists(), &brute(&objects, &lights), "one light");

    // One ordinary object moved.
    let o = objects
        .iter()
        .position(|b| !b.is_empty() && (b.max - b.min).max_element() < 5.0)
        .unwrap();
    objects[o].min.x += 1.0;
    objects[o].max.x += 1.0;
    builder.update(&objects, &lights, &[o as u32], &[]);
    let stats = builder.stats();
    assert_eq!((stats.changed_lights, stats.moved_objects), (0, 1));
    assert_eq!(stats.lists_rewritten, 1);
    assert_same(builder.lists(), &brute(&objects, &lights), "one object");
}

#[test]
fn comparator_reports_a_dropped_light() {
    let (objects, lights) = scene(3, 300, 120);
    let lists = LightListBuilder::new().rebuild(&objects, &lights).clone();
    let victim = (0..lists.len())
        .find(|&i| lists.for_object(i).len() >= 2)
        .expect("some object has two lights");
    let dropped = lists.for_object(victim)[1];
    let damaged = ObjectLightLists::from_lists((0..lists.len()).map(|i| {
        lists
            .for_object(i)
            .iter()
            .copied()
            .filter(move |&l| i != victim || l != dropped)
            .collect::<Vec<_>>()
    }));
    assert_eq!(damaged.lights().len(), lists.lights().len() - 1);
    match damaged.first_mismatch(&lists) {
        Some(ListMismatch::Object {
            object,
            missing,
            extra,
            ..
        }) => {
            assert_eq!((object, missing, extra), (victim, vec![dropped], vec![]));
        }
        other => panic!("the dropped light went unnoticed: {other:?}"),
    }
    assert!(lists.first_mismatch(&lists).is_none());
    let fewer = ObjectLightLists::from_lists(lists.iter().take(5).map(|l| l.to_vec()));
    assert_eq!(
        fewer.first_mismatch(&lists),
        Some(ListMismatch::ObjectCount {
            actual: 5,
            expected: lists.len()
        })
    );
}

/// Never misses a light that shades some point of the box: sample points of ordinary
/// boxes and evaluate the shading code's irradiance.
#[test]
fn lists_never_miss_a_light_that_shades_the_box() {
    let mut rng = Rng(2024);
    let (objects, lights) = scene(11, 400, 200);
    let lists = LightListBuilder::new().rebuild(&objects, &lights).clone();
    let mut lit = 0;
    for (i, b) in objects.iter().enumerate() {
        if b.is_empty() || !b.min.is_finite() || !b.max.is_finite() || b.max.y > 1e3 {
            continue;
        }
        let list = lists.for_object(i);
        for _ in 0..24 {
            let p = b.min + (b.max - b.min) * rng.vec(Vec3::ZERO, Vec3::ONE);
            for (l, light) in lights.iter().enumerate() {
                if !light.position.is_finite() || light.cos_outer.is_nan() {
                    continue; // shading is NaN there anyway
                }
                let (_, irradiance) = light_incidence(light, p);
                if irradiance.max_element() > 0.0 {
                    lit += 1;
                    assert!(
                        list.binary_search(&(l as u32)).is_ok(),
                        "object {i} {b:?} misses light {l} {light:?} shading {p}"
                    );
                }
            }
        }
    }
    assert!(lit > 1000, "only {lit} lit samples");
}

/// Tight enough to matter: a spot light's list is far shorter than its range ball's.
#[test]
fn spot_lists_are_tighter_than_their_range_spheres() {
    let mut rng = Rng(77);
    let objects: Vec<Aabb> = (0..3000)
        .map(|_| {
            boxed(
                rng.vec(Vec3::new(-HALF, 0.0, -HALF), Vec3::new(HALF, 3.0, HALF)),
                Vec3::splat(0.3),
            )
        })
        .collect();
    let spots: Vec<LightData> = (0..200)
        .map(|_| {
            let p = rng.vec(Vec3::new(-HALF, 1.0, -HALF), Vec3::new(HALF, 6.0, HALF));
            light(LightType::Spot, p, rng.unit(), 10.0, 25.0)
        })
        .collect();
    let balls: Vec<LightData> = spots
        .iter()
        .map(|s| light(LightType::Point, s.position, s.direction, s.range, 0.0))
        .collect();
    let mut builder = LightListBuilder::new();
    let cone_entries = builder.rebuild(&objects, &spots).lights().len();
    let ball_entries = builder.rebuild(&objects, &balls).lights().len();
    // A 25° sector is about 5% of its ball; boxes and the conservative cone test widen it.
    assert!(
        cone_entries * 5 < ball_entries,
        "{cone_entries} cone entries vs {ball_entries} ball entries"
    );
    // Without the cone test (bounding sphere only) it would be about a third.
    let bounding_only = objects
        .iter()
        .map(|b| {
            spots
                .iter()
                .filter(|s| {
                    let shape = LightShape::new(s);
                    let (c, r) = shape.bounding_sphere().unwrap();
                    let d = (b.min - c).max(c - b.max).max(Vec3::ZERO);
                    d.length_squared() <= r * r
                })
                .count()
        })
        .sum::<usize>();
    assert!(
        cone_entries * 2 < bounding_only,
        "{cone_entries} vs {bounding_only}"
    );
}

/// Counts this thread's heap allocations, to check the steady state allocates nothing.
mod counting {
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;

    pub struct Counting;

    thread_local! {
        pub static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
    }

    // SAFETY: forwards to the system allocator, only counting.
    unsafe impl GlobalAlloc for Counting {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
            unsafe { System.alloc(layout) }
        }

        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            unsafe { System.dealloc(ptr, layout) }
        }

        unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
            let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
            unsafe { System.realloc(ptr, layout, new_size) }
        }
    }

    pub fn count() -> usize {
        ALLOCATIONS.with(|n| n.get())
    }
}

#[global_allocator]
static ALLOCATOR: counting::Counting = counting::Counting;

#[test]
fn steady_updates_and_rebuilds_do_not_allocate() {
    let mut rng = Rng(31);
    let (objects, lights) = scene(8, 800, 300);
    let (mut moved_objects, mut moved_lights) = (objects.clone(), lights.clone());
    let (mo, ml) = perturb(&mut rng, &mut moved_objects, &mut moved_lights, 0.1, 0.1);
    let mut builder = LightListBuilder::new();
    builder.set_rebuild_fraction(1.0);
    builder.rebuild(&objects, &lights);
    let step = |builder: &mut LightListBuilder, i: usize| {
        if i.is_multiple_of(2) {
            builder.update(&moved_objects, &moved_lights, &mo, &ml);
        } else {
            builder.update(&objects, &lights, &mo, &ml);
        }
    };
    // Warm-up grows every buffer to its working size.
    for i in 0..6 {
        step(&mut builder, i);
    }
    let before = counting::count();
    for i in 0..10 {
        step(&mut builder, i);
    }
    assert_eq!(counting::count() - before, 0, "updates allocated");
    assert!(!builder.stats().full_rebuild && builder.stats().lists_rewritten > 0);

    for _ in 0..3 {
        builder.rebuild(&objects, &lights);
    }
    let before = counting::count();
    for _ in 0..5 {
        builder.rebuild(&objects, &lights);
    }
    assert_eq!(counting::count() - before, 0, "rebuilds allocated");
}
