// Light-evaluation counters (flag COUNT) and the heat-map colour (flag HEATMAP).
// `counters` holds two 64-bit sums as (lo, hi) pairs: evaluated, then useful; the
// opaque passes' first, then (from `counter_base` 4) the transparency pass's.
#flags COUNT
#if COUNT
@group(1) @binding(5) var<storage, read_write> counters: array<atomic<u32>, 8>;
var<private> counter_base: u32 = 0u;

fn add64(lo: u32, v: u32) {
    if v == 0u {
        return;
    }
    let old = atomicAdd(&counters[lo], v);
    if old + v < old {
        atomicAdd(&counters[lo + 1u], 1u);
    }
}
#endif

// Once per pixel: how many lights were evaluated, and how many of them reached the pixel.
fn flush_counts(evaluated: u32, useful: u32) {
#if COUNT
    add64(counter_base, evaluated);
    add64(counter_base + 2u, useful);
#endif
}

// Black for 0, then blue → cyan → green → yellow → red → white on a log2 scale up to 256.
fn heat_color(n: u32) -> vec3<f32> {
    if n == 0u {
        return vec3<f32>(0.0);
    }
    let t = clamp(log2(f32(n) + 1.0) / 8.0, 0.0, 1.0);
    let stops = array<vec3<f32>, 6>(
        vec3<f32>(0.0, 0.0, 0.6), vec3<f32>(0.0, 0.6, 1.0), vec3<f32>(0.0, 0.9, 0.2),
        vec3<f32>(1.0, 0.9, 0.0), vec3<f32>(1.0, 0.1, 0.0), vec3<f32>(1.0, 1.0, 1.0));
    let x = t * 5.0;
    let i = min(u32(x), 4u);
    return mix(stops[i], stops[i + 1u], x - f32(i));
}
