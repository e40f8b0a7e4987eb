// Clustered deferred shading: each pixel uses its cluster's (tile × depth slice) light list.
#include "common/deferred.wgsl"
#include "common/fullscreen.wgsl"
#include "common/clusters.wgsl"

@group(1) @binding(9) var<storage, read> tile_bounds: array<vec4<f32>>;

fn list_of(px: vec2<i32>, depth: f32) -> u32 {
    let dims = cluster_dims(view);
    let tile = vec2<u32>(px) / CLUSTER_TILE;
    let slice = tile_slice_of(tile_bounds[tile.y * dims.x + tile.x], view.camera_position.w / depth);
    return cluster_index(dims, vec3<u32>(tile, slice));
}

#include "common/list_shade.wgsl"
