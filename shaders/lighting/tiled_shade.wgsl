// Tiled deferred shading: each pixel loops over its tile's lights, or over every
// light when the tile's list overflowed.
#include "common/deferred.wgsl"
#include "common/fullscreen.wgsl"
#include "common/tiles.wgsl"

@group(1) @binding(6) var<storage, read> tile_counts: array<u32>;
@group(1) @binding(7) var<storage, read> tile_lights: array<u32>;

@fragment
fn fs(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let px = vec2<i32>(frag.xy);
    let depth = textureLoad(depth_texture, px, 0);
    if depth <= 0.0 {
        return background();
    }
    var sh = begin_shading(px, frag.xy, depth);
    let tile = tile_index(view, vec2<u32>(px) / TILE);
    let count = tile_counts[tile];
    if count <= TILE_CAPACITY {
        for (var k = 0u; k < count; k++) {
            add_light(&sh, tile_lights[tile * TILE_CAPACITY + k]);
        }
    } else {
        for (var i = 0u; i < view.light_count; i++) {
            add_light(&sh, i);
        }
    }
    return finish_shading(sh);
}
