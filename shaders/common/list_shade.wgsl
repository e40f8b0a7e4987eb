// Full-screen shading from per-tile or per-cluster light lists. The including file
// defines `LIST_CAPACITY` and `fn list_of(px, depth) -> u32`. A count above the
// capacity marks an overflowing list: its pixels loop over every light. Every loop
// stays far below lavapipe's 65,535 loop iterations per shader invocation (see
// `add_every_light`). Entries are 16-bit, two to a word (`common/packed_lists.wgsl`):
// each iteration reads one word and evaluates its two lights.
#flags LIGHT_UBO NO_LIGHTS
@group(1) @binding(6) var<storage, read> list_counts: array<u32>;
@group(1) @binding(7) var<storage, read> list_words: array<u32>;

#include "common/shade_entries.wgsl"

fn shade_pixel(frag: vec4<f32>) -> vec4<f32> {
    let px = vec2<i32>(frag.xy);
    let depth = textureLoad(depth_texture, px, 0).r;
    if depth <= 0.0 {
        return sky(frag.xy);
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
    // Exit test at the end (`break if`): a loop testing at the top runs one more
    // iteration, its lanes all masked off, before a SIMD driver sees that none is left.
    if n > 0u {
        let base = list * (LIST_CAPACITY / 2u);
        var k = 0u;
        loop {
            var i = k;
            var j = k + 1u;
            if !overflow {
                let w = list_words[base + k / 2u];
                i = w & 0xffffu;
                j = w >> 16u;
            }
            add_light(&sh, i);
            if k + 1u < n {
                add_light(&sh, j);
            }
            continuing {
                k += 2u;
                break if k >= n;
            }
        }
    }
#else
    if count > LIST_CAPACITY {
        add_every_light(&sh);
    } else if count > 0u {
        let base = list * (LIST_CAPACITY / 2u);
        var k = 0u;
        loop {
            let w = list_words[base + k / 2u];
            add_light(&sh, w & 0xffffu);
            if k + 1u < count {
                add_light(&sh, w >> 16u);
            }
            continuing {
                k += 2u;
                break if k >= count;
            }
        }
    }
#endif
#endif
    return finish_shading(sh);
}
