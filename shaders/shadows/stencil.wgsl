// The shadow stencil: marks (stencil 1) the 16×16 tiles that a shadow-mapped light may
// reach, one quad per tile the light-list culling flagged (`tile_shadowed`). The
// full-screen lighting pass then runs its SHADOWS variant only on marked pixels and the
// plain variant on the rest (stencil 0): lavapipe runs the whole shadow lookup for every
// pixel a shader invocation covers, whatever its branches say, but skips pixels the
// early stencil test rejects. No fragment shader: the marks are fixed-function.
#include "common/view.wgsl"
#include "common/tiles.wgsl"

@group(0) @binding(0) var<uniform> view: View;
// Per 16×16 tile: 1 when a shadow-mapped light is in one of its lists.
@group(1) @binding(0) var<storage, read> tile_shadowed: array<u32>;

// Six vertices per tile, one instance (lavapipe sets up each instance of a draw
// separately): the tile's quad, or nothing for an unflagged tile.
@vertex
fn vs(@builtin(vertex_index) index: u32) -> @builtin(position) vec4<f32> {
    let tile = index / 6u;
    if tile_shadowed[tile] == 0u {
        return vec4<f32>(0.0, 0.0, 0.0, 1.0);
    }
    let size = vec2<u32>(view.size.xy);
    let tiles_x = (size.x + TILE - 1u) / TILE;
    // Two triangles: (0,0) (0,1) (1,0), (1,0) (0,1) (1,1).
    let corners = array<vec2<u32>, 6>(vec2<u32>(0u, 0u), vec2<u32>(0u, 1u), vec2<u32>(1u, 0u), vec2<u32>(1u, 0u), vec2<u32>(0u, 1u), vec2<u32>(1u, 1u));
    let px = vec2<f32>(min((vec2<u32>(tile % tiles_x, tile / tiles_x) + corners[index % 6u]) * TILE, size));
    return vec4<f32>(px.x * view.size.z * 2.0 - 1.0, 1.0 - px.y * view.size.w * 2.0, 0.0, 1.0);
}
