// Forward lighting with per-object light lists: each fragment loops over the lights
// whose volume touches its object's bounds (`list` = first, count in `light_indices`).
// One variant per list capacity, with a loop of constant trip count the compiler can
// unroll; objects are drawn grouped by variant. LIST_ANY loops to the list's length.
#flags LIST_4 LIST_8 LIST_16 LIST_32 LIST_ANY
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

@fragment @early_depth_test(force)
fn fs(in: VertexOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    var sh = forward_shading(in, front);
    let first = in.list.x;
    let count = in.list.y;
#if LIST_ANY
    // The exit test at the end: see `common/list_shade.wgsl`.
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
    return finish_shading(sh);
}
