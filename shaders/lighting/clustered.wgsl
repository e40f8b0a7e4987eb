// Clustered deferred shading: each pixel loops over its cluster's lights, or over
// every light when that cluster overflowed.
#include "common/deferred.wgsl"
#include "common/fullscreen.wgsl"
#include "common/clusters.wgsl"

@group(1) @binding(6) var<storage, read> cluster_counts: array<u32>;
@group(1) @binding(7) var<storage, read> cluster_lights: array<u32>;

@fragment
fn fs(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let px = vec2<i32>(frag.xy);
    let depth = textureLoad(depth_texture, px, 0);
    if depth <= 0.0 {
        return background();
    }
    var sh = begin_shading(px, frag.xy, depth);
    let dims = cluster_dims(view);
    let dist = view.camera_position.w / depth;
    let ci = cluster_index(dims, vec3<u32>(vec2<u32>(px) / CLUSTER_TILE, slice_of(view, dist)));
    let count = cluster_counts[ci];
    if count <= CLUSTER_CAPACITY {
        for (var k = 0u; k < count; k++) {
            add_light(&sh, cluster_lights[ci * CLUSTER_CAPACITY + k]);
        }
    } else {
        for (var i = 0u; i < view.light_count; i++) {
            add_light(&sh, i);
        }
    }
    return finish_shading(sh);
}
