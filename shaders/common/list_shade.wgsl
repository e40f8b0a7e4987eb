// Full-screen shading from per-tile or per-cluster light lists. The including file
// defines `LIST_CAPACITY` and `fn list_of(px, depth) -> u32`. A count above the
// capacity marks an overflowing list: its pixels loop over every light. Every loop
// stays far below lavapipe's 65,535 loop iterations per shader invocation (see
// `add_every_light`).
@group(1) @binding(6) var<storage, read> list_counts: array<u32>;
@group(1) @binding(7) var<storage, read> list_lights: array<u32>;

#include "common/shade_entries.wgsl"

fn shade_pixel(frag: vec4<f32>) -> vec4<f32> {
    let px = vec2<i32>(frag.xy);
    let depth = textureLoad(depth_texture, px, 0).r;
    if depth <= 0.0 {
        return background();
    }
    var sh = begin_shading(px, frag.xy, depth);
#if NO_LIGHTS
    // No loop: lavapipe would run its first iteration anyway.
#else
    let list = list_of(px, depth);
    let count = list_counts[list];
#if LIGHT_UBO
    // One loop for both cases: lavapipe runs a loop's first iteration even when no
    // pixel of the SIMD group enters it, so a separate fallback loop would cost every
    // pixel four light evaluations. At most LIGHT_UBO_CAPACITY iterations.
    let overflow = count > LIST_CAPACITY;
    let n = select(count, view.light_count, overflow);
    for (var k = 0u; k < n; k++) {
        var i = k;
        if !overflow {
            i = list_lights[list * LIST_CAPACITY + k];
        }
        add_light(&sh, i);
    }
#else
    if count <= LIST_CAPACITY {
        for (var k = 0u; k < count; k++) {
            add_light(&sh, list_lights[list * LIST_CAPACITY + k]);
        }
    } else {
        add_every_light(&sh);
    }
#endif
#endif
    return finish_shading(sh);
}
