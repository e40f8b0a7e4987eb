// Clustered deferred shading: each pixel uses its cluster's (tile × depth slice) light list.
#include "common/deferred.wgsl"
#include "common/fullscreen.wgsl"
#include "common/clusters.wgsl"

const LIST_CAPACITY: u32 = CLUSTER_CAPACITY;

fn list_of(px: vec2<i32>, depth: f32) -> u32 {
    let slice = slice_of(view, view.camera_position.w / depth);
    return cluster_index(cluster_dims(view), vec3<u32>(vec2<u32>(px) / CLUSTER_TILE, slice));
}

#include "common/list_shade.wgsl"
