// Cluster tile bounds: the nearest and farthest view distance of the geometry each
// 16×16 tile's pixels hold, which the tile's depth slices span. One invocation walks
// a whole tile: on SIMD drivers that is far cheaper than a workgroup per tile reducing
// through shared atomics and barriers (36 ms against a few at 720p on lavapipe).
#include "common/view.wgsl"
#include "common/clusters.wgsl"

@group(0) @binding(0) var<uniform> view: View;
@group(1) @binding(0) var depth_texture: texture_2d<f32>;
@group(1) @binding(4) var<storage, read_write> tile_bounds: array<vec4<f32>>;

@compute @workgroup_size(64)
fn cs(@builtin(global_invocation_id) gid: vec3<u32>) {
    let dims = cluster_dims(view);
    if gid.x >= dims.x * dims.y {
        return;
    }
    let tile = vec2<u32>(gid.x % dims.x, gid.x / dims.x);
    let size = vec2<u32>(view.size.xy);
    let p0 = tile * CLUSTER_TILE;
    let p1 = min(p0 + vec2<u32>(CLUSTER_TILE), size);
    var lo = 3.0e38;
    var hi = 0.0;
    for (var y = p0.y; y < p1.y; y++) {
        for (var x = p0.x; x < p1.x; x++) {
            let depth = textureLoad(depth_texture, vec2<i32>(vec2<u32>(x, y)), 0).r;
            if depth > 0.0 {
                lo = min(lo, depth);
                hi = max(hi, depth);
            }
        }
    }
    // Reverse-Z: the largest depth is the nearest; distance = near / depth, the very
    // expression the shading pass uses per pixel.
    let near = view.camera_position.w;
    var b = vec4<f32>(0.0);
    if hi > 0.0 {
        b = tile_bounds_of(near / hi, near / lo);
    }
    tile_bounds[gid.x] = b;
}
