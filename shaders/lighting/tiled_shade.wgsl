// Tiled deferred shading: each pixel uses its 16×16 tile's light list.
#include "common/deferred.wgsl"
#include "common/fullscreen.wgsl"
#include "common/tiles.wgsl"

fn list_of(px: vec2<i32>, depth: f32) -> u32 {
    return tile_index(view, vec2<u32>(px) / TILE);
}

#include "common/list_shade.wgsl"
