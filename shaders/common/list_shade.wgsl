// Full-screen shading from per-tile or per-cluster light lists. The including file
// defines `fn list_of(px, depth) -> u32`. A list's head is (count, first entry); a
// count with LIST_OVERFLOW set marks an overflowing list: its pixels loop over every
// light. Every loop
// stays far below lavapipe's 65,535 loop iterations per shader invocation (see
// `add_every_light`). Entries are 16-bit, two to a word (`common/packed_lists.wgsl`):
// each iteration reads one word and evaluates its two lights.
#flags LIGHT_UBO LIGHT_WINDOWS NO_LIGHTS
@group(1) @binding(6) var<storage, read> list_heads: array<vec2<u32>>;
@group(1) @binding(7) var<storage, read> list_words: array<u32>;

#include "common/shade_entries.wgsl"
#include "common/packed_lists.wgsl"
#if LIGHT_WINDOWS
// Windows 1..7 of the uniform light table (window 0 is `light_table`); see
// `common/packed_lists.wgsl`.
@group(1) @binding(20) var<uniform> light_window_1: LightTable;
@group(1) @binding(21) var<uniform> light_window_2: LightTable;
@group(1) @binding(22) var<uniform> light_window_3: LightTable;
@group(1) @binding(23) var<uniform> light_window_4: LightTable;
@group(1) @binding(24) var<uniform> light_window_5: LightTable;
@group(1) @binding(25) var<uniform> light_window_6: LightTable;
@group(1) @binding(26) var<uniform> light_window_7: LightTable;
#endif

fn shade_pixel(frag: vec4<f32>) -> vec4<f32> {
    let px = vec2<i32>(frag.xy);
    let depth = textureLoad(depth_texture, px, 0).r;
    if !GEOMETRY_ONLY && depth <= 0.0 {
        return sky(frag.xy);
    }
    var sh = begin_shading(px, frag.xy, depth);
#if NO_LIGHTS
    // No loop: lavapipe would run its first iteration anyway.
#else
    let list = list_of(px, depth);
    let head = list_heads[list];
    let count = head.x;
#if LIGHT_WINDOWS
    // One loop per window of uniform lights, each reading its own binding, written out
    // eight times: WGSL cannot index bindings, and a `switch` over the window inside one
    // loop would cost every light all eight cases' loads on drivers that run every
    // branch (lavapipe). `windows`
    // comes from the view uniform, so a driver skips the windows past it outright;
    // a list of which a part overflows lights with every light, from the storage buffer.
    let windows = light_windows(view.light_count);
    var overflow = false;
    for (var w = 0u; w < windows; w++) {
        overflow = overflow || list_heads[list * windows + w].x >= LIST_OVERFLOW;
    }
    if overflow {
        add_every_light(&sh);
    } else {
    if windows > 0u {
        let h = list_heads[list * windows + 0u];
        if h.x > 0u {
            let base = h.y / 2u;
            var k = 0u;
            loop {
                let word = list_words[base + k / 2u];
                let i = word & 0xffffu;
                let j = word >> 16u;
                add_light_with(&sh, i, light_table.lights[i % LIGHT_WINDOW]);
                if k + 1u < h.x {
                    add_light_with(&sh, j, light_table.lights[j % LIGHT_WINDOW]);
                }
                continuing {
                    k += 2u;
                    break if k >= h.x;
                }
            }
        }
    }
    if windows > 1u {
        let h = list_heads[list * windows + 1u];
        if h.x > 0u {
            let base = h.y / 2u;
            var k = 0u;
            loop {
                let word = list_words[base + k / 2u];
                let i = word & 0xffffu;
                let j = word >> 16u;
                add_light_with(&sh, i, light_window_1.lights[i % LIGHT_WINDOW]);
                if k + 1u < h.x {
                    add_light_with(&sh, j, light_window_1.lights[j % LIGHT_WINDOW]);
                }
                continuing {
                    k += 2u;
                    break if k >= h.x;
                }
            }
        }
    }
    if windows > 2u {
        let h = list_heads[list * windows + 2u];
        if h.x > 0u {
            let base = h.y / 2u;
            var k = 0u;
            loop {
                let word = list_words[base + k / 2u];
                let i = word & 0xffffu;
                let j = word >> 16u;
                add_light_with(&sh, i, light_window_2.lights[i % LIGHT_WINDOW]);
                if k + 1u < h.x {
                    add_light_with(&sh, j, light_window_2.lights[j % LIGHT_WINDOW]);
                }
                continuing {
                    k += 2u;
                    break if k >= h.x;
                }
            }
        }
    }
    if windows > 3u {
        let h = list_heads[list * windows + 3u];
        if h.x > 0u {
            let base = h.y / 2u;
            var k = 0u;
            loop {
                let word = list_words[base + k / 2u];
                let i = word & 0xffffu;
                let j = word >> 16u;
                add_light_with(&sh, i, light_window_3.lights[i % LIGHT_WINDOW]);
                if k + 1u < h.x {
                    add_light_with(&sh, j, light_window_3.lights[j % LIGHT_WINDOW]);
                }
                continuing {
                    k += 2u;
                    break if k >= h.x;
                }
            }
        }
    }
    if windows > 4u {
        let h = list_heads[list * windows + 4u];
        if h.x > 0u {
            let base = h.y / 2u;
            var k = 0u;
            loop {
                let word = list_words[base + k / 2u];
                let i = word & 0xffffu;
                let j = word >> 16u;
                add_light_with(&sh, i, light_window_4.lights[i % LIGHT_WINDOW]);
                if k + 1u < h.x {
                    add_light_with(&sh, j, light_window_4.lights[j % LIGHT_WINDOW]);
                }
                continuing {
                    k += 2u;
                    break if k >= h.x;
                }
            }
        }
    }
    if windows > 5u {
        let h = list_heads[list * windows + 5u];
        if h.x > 0u {
            let base = h.y / 2u;
            var k = 0u;
            loop {
                let word = list_words[base + k / 2u];
                let i = word & 0xffffu;
                let j = word >> 16u;
                add_light_with(&sh, i, light_window_5.lights[i % LIGHT_WINDOW]);
                if k + 1u < h.x {
                    add_light_with(&sh, j, light_window_5.lights[j % LIGHT_WINDOW]);
                }
                continuing {
                    k += 2u;
                    break if k >= h.x;
                }
            }
        }
    }
    if windows > 6u {
        let h = list_heads[list * windows + 6u];
        if h.x > 0u {
            let base = h.y / 2u;
            var k = 0u;
            loop {
                let word = list_words[base + k / 2u];
                let i = word & 0xffffu;
                let j = word >> 16u;
                add_light_with(&sh, i, light_window_6.lights[i % LIGHT_WINDOW]);
                if k + 1u < h.x {
                    add_light_with(&sh, j, light_window_6.lights[j % LIGHT_WINDOW]);
                }
                continuing {
                    k += 2u;
                    break if k >= h.x;
                }
            }
        }
    }
    if windows > 7u {
        let h = list_heads[list * windows + 7u];
        if h.x > 0u {
            let base = h.y / 2u;
            var k = 0u;
            loop {
                let word = list_words[base + k / 2u];
                let i = word & 0xffffu;
                let j = word >> 16u;
                add_light_with(&sh, i, light_window_7.lights[i % LIGHT_WINDOW]);
                if k + 1u < h.x {
                    add_light_with(&sh, j, light_window_7.lights[j % LIGHT_WINDOW]);
                }
                continuing {
                    k += 2u;
                    break if k >= h.x;
                }
            }
        }
    }
    }
#else
#if LIGHT_UBO
    // One loop for both cases: lavapipe runs a loop's first iteration even when no
    // pixel of the SIMD group enters it, so a separate fallback loop would cost every
    // pixel four light evaluations. At most LIGHT_UBO_CAPACITY iterations.
    let overflow = count >= LIST_OVERFLOW;
    let n = select(count, view.light_count, overflow);
    // Exit test at the end (`break if`): a loop testing at the top runs one more
    // iteration, its lanes all masked off, before a SIMD driver sees that none is left.
    if n > 0u {
        let base = head.y / 2u;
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
    if count >= LIST_OVERFLOW {
        add_every_light(&sh);
    } else if count > 0u {
        let base = head.y / 2u;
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
#endif
    return finish_shading(sh);
}
