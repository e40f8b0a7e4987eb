// Forward shading of blended (alphaMode BLEND) surfaces over the lit opaque image. Each
// fragment loops over its object's CPU light list (`list` = first, count in
// `light_indices`), as forward-lists does: the tile and cluster lists are built from
// opaque depth and would miss lights in front of it. One list variant per frame, so the
// back-to-front order needs no pipeline switches. The output is premultiplied: sorted
// draws blend it with (One, OneMinusSrcAlpha); under OIT it goes into the weighted
// accumulation and revealage targets (McGuire & Bavoil 2013), resolved by `oit_composite`.
#flags LIST_4 LIST_8 LIST_16 LIST_32 LIST_ANY OIT COUNT
#include "common/forward.wgsl"

@group(1) @binding(6) var<storage, read> light_indices: array<u32>;

#if LIST_4
const LIST_CAP: u32 = 4u;
#endif
#if LIST_8
const LIST_CAP: u32 = 8u;
#endif
#if LIST_16
const LIST_CAP: u32 = 16u;
#endif
#if LIST_32
const LIST_CAP: u32 = 32u;
#endif

// Lit radiance times alpha, and alpha (clamped to [0, 1]).
fn shade_transparent(in: VertexOut, front: bool) -> vec4<f32> {
#if COUNT
    counter_base = 4u;
#endif
    let s = instance_surface(in, front);
    var sh = surface_shading(s, in);
    let first = in.list.x;
    let count = in.list.y;
#if LIST_ANY
    if count > 0u {
        var k = 0u;
        loop {
            add_light(&sh, light_indices[first + k]);
            continuing {
                k++;
                break if k >= count;
            }
        }
    }
#else
    for (var k = 0u; k < LIST_CAP; k++) {
        if k < count {
            add_light(&sh, light_indices[first + k]);
        }
    }
#endif
    let c = finish_shading(sh);
    let a = clamp(s.base.a, 0.0, 1.0);
    return vec4<f32>(c.rgb * a, a);
}

#if OIT
struct OitOut {
    // sum of w * (premultiplied colour, alpha)
    @location(0) accumulation: vec4<f32>,
    // blended as dst * (1 - alpha): the product of every layer's (1 - alpha)
    @location(1) revealage: vec4<f32>,
}

// A depth weight of a fragment at view distance `z` in the form of McGuire & Bavoil's
// eq. 7, cubic rather than quadratic in z (nearer layers count more: on the crossing
// panes FLIP 0.0326 against 0.0354 with eq. 7 itself, BENCHMARKS.md), clamped so that
// f16 sums of HDR radiance keep their range.
fn oit_weight(a: f32, z: f32) -> f32 {
    let w = 10.0 / (1e-5 + pow(z / 5.0, 3.0) + pow(z / 200.0, 6.0));
    return a * clamp(w, 1e-2, 3e3);
}

@fragment @early_depth_test(force)
fn fs(in: VertexOut, @builtin(front_facing) front: bool) -> OitOut {
    let c = shade_transparent(in, front);
    // Reverse-Z, infinite far: clip z = near / view distance.
    let z = view.camera_position.w / max(in.clip.z, 1e-30);
    let w = oit_weight(c.a, z);
    var out: OitOut;
    out.accumulation = c * w;
    out.revealage = vec4<f32>(c.a);
    return out;
}
#else
@fragment @early_depth_test(force)
fn fs(in: VertexOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    return shade_transparent(in, front);
}
#endif
