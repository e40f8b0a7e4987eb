//! Per-object light lists for 10,000 objects × 4,096 point lights of range 5 m, single
//! core: a full rebuild, updates after 10 % (and 1 %) of the lights and of the objects
//! moved, and the brute-force objects × lights loop for scale.
//!
//! `cargo bench --bench light_lists` (criterion reports medians; see BENCHMARKS.md).
//!
//! Two arenas: boxes of 0.5–3 m on a 400 m × 400 m ground (about 3 lights per object),
//! and the same on a 150 m × 150 m ground (about 20 lights per object, the dense case
//! the renderer's list variants are sized for).

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use glam::Vec3;
use lamplight::frame::{LightData, LightType};
use lamplight::lights::{LightListBuilder, ObjectLightLists, force_baseline_simd};
use lamplight::math::Aabb;
use std::hint::black_box;
use std::time::Duration;

const OBJECTS: usize = 10_000;
const LIGHTS: usize = 4_096;
const RANGE: f32 = 5.0;

/// SplitMix64.
struct Rng(u64);

impl Rng {
    fn f(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
    }

    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.f()
    }
}

struct Arena {
    objects: Vec<Aabb>,
    lights: Vec<LightData>,
}

/// The arena with some objects and lights moved by up to 2 m, and which.
struct Moved {
    objects: Vec<Aabb>,
    lights: Vec<LightData>,
    object_indices: Vec<u32>,
    light_indices: Vec<u32>,
}

fn arena(ground: f32, seed: u64) -> Arena {
    let mut rng = Rng(seed);
    let half = 0.5 * ground;
    let objects: Vec<Aabb> = (0..OBJECTS)
        .map(|_| {
            let size = Vec3::new(
                rng.range(0.5, 3.0),
                rng.range(0.5, 3.0),
                rng.range(0.5, 3.0),
            );
            let min = Vec3::new(rng.range(-half, half), 0.0, rng.range(-half, half));
            Aabb {
                min,
                max: min + size,
            }
        })
        .collect();
    let lights: Vec<LightData> = (0..LIGHTS)
        .map(|_| LightData {
            ty: LightType::Point,
            position: Vec3::new(
                rng.range(-half, half),
                rng.range(0.5, 4.0),
                rng.range(-half, half),
            ),
            direction: Vec3::NEG_Y,
            radiance: Vec3::splat(20.0),
            range: RANGE,
            cos_inner: -1.0,
            cos_outer: -1.0,
            radius: 0.0,
            shadows: Default::default(),
            baked: false,
        })
        .collect();
    Arena { objects, lights }
}

/// Moves every `every`-th object and light.
fn moved(a: &Arena, every: usize, seed: u64) -> Moved {
    let mut rng = Rng(seed);
    let mut m = Moved {
        objects: a.objects.clone(),
        lights: a.lights.clone(),
        object_indices: Vec::new(),
        light_indices: Vec::new(),
    };
    for (i, b) in m.objects.iter_mut().enumerate() {
        if i % every == every / 3 {
            let d = Vec3::new(rng.range(-2.0, 2.0), 0.0, rng.range(-2.0, 2.0));
            *b = Aabb {
                min: b.min + d,
                max: b.max + d,
            };
            m.object_indices.push(i as u32);
        }
    }
    for (i, l) in m.lights.iter_mut().enumerate() {
        if i % every == every / 2 {
            l.position += Vec3::new(rng.range(-2.0, 2.0), 0.0, rng.range(-2.0, 2.0));
            m.light_indices.push(i as u32);
        }
    }
    m
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("light_lists");
    group.warm_up_time(Duration::from_secs(1));
    group.measurement_time(Duration::from_secs(4));
    for ground in [150.0f32, 400.0] {
        let a = arena(ground, 1);
        let name = format!("{ground}m");

        let mut builder = LightListBuilder::new();
        let lists = builder.rebuild(&a.objects, &a.lights).clone();
        assert!(
            lists
                .first_mismatch(&ObjectLightLists::brute_force(&a.objects, &a.lights))
                .is_none()
        );
        let stats = builder.stats();
        eprintln!(
            "{name}: {} objects × {} lights, {:.1} lights per object (max {}), \
             tiles of {:.2} m, {:.1} list entries tested per object",
            a.objects.len(),
            a.lights.len(),
            lists.lights().len() as f64 / lists.len() as f64,
            lists.max_per_object(),
            builder.tile_size(),
            stats.entries_tested as f64 / a.objects.len() as f64,
        );

        group.bench_function(BenchmarkId::new("rebuild", &name), |b| {
            b.iter(|| {
                black_box(builder.rebuild(black_box(&a.objects), black_box(&a.lights)));
            })
        });
        // The same with the x86-64 baseline (SSE2) filter, for CPUs without AVX2.
        force_baseline_simd(true);
        group.bench_function(BenchmarkId::new("rebuild_sse2", &name), |b| {
            b.iter(|| {
                black_box(builder.rebuild(black_box(&a.objects), black_box(&a.lights)));
            })
        });
        force_baseline_simd(false);

        // Alternate between the two states, so that every update sees the same share of
        // objects and lights moved.
        for (percent, every) in [(10, 10), (1, 100)] {
            let m = moved(&a, every, 2);
            builder.rebuild(&a.objects, &a.lights);
            let mut flip = false;
            let mut updates = 0;
            let id = BenchmarkId::new(format!("update_{percent}pct"), &name);
            group.bench_function(id, |b| {
                b.iter(|| {
                    flip = !flip;
                    updates += 1;
                    let (objects, lights) = if flip {
                        (&m.objects, &m.lights)
                    } else {
                        (&a.objects, &a.lights)
                    };
                    black_box(builder.update(objects, lights, &m.object_indices, &m.light_indices));
                })
            });
            if updates == 0 {
                continue; // filtered out
            }
            let stats = builder.stats();
            assert!(!stats.full_rebuild, "{stats:?}");
            eprintln!(
                "{name} update: {} objects and {} lights moved, {} lists rewritten",
                stats.moved_objects, stats.changed_lights, stats.lists_rewritten
            );
            let (objects, lights) = if flip {
                (&m.objects, &m.lights)
            } else {
                (&a.objects, &a.lights)
            };
            assert!(
                builder
                    .lists()
                    .first_mismatch(LightListBuilder::new().rebuild(objects, lights))
                    .is_none()
            );
        }
    }

    let a = arena(150.0, 1);
    group.sample_size(10);
    group.bench_function(BenchmarkId::new("brute_force", "150m"), |b| {
        b.iter(|| black_box(ObjectLightLists::brute_force(&a.objects, &a.lights)))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
