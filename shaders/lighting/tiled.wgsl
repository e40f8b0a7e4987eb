// Tiled culling: one workgroup per 16×16 tile finds the tile's depth bounds and culls
// every light against the tile's sub-frustum into the tile's list (and under
// SHADOW_TILES flags the tile when a shadow-mapped light is in it). It runs twice:
// counting each tile's entries (LIST_COUNT), then, with the lists' offsets in the pool
// known, filling them (`common/packed_lists.wgsl`). A tile the pool cannot hold
// overflows, and the shading pass lights it with every light.
#flags SHADOW_TILES LIST_COUNT
#include "common/view.wgsl"
#include "common/lights.wgsl"
#include "common/culling.wgsl"
#include "common/tiles.wgsl"

@group(0) @binding(0) var<uniform> view: View;
@group(1) @binding(0) var depth_texture: texture_2d<f32>;
@group(1) @binding(1) var<storage, read> lights: array<Light>;
@group(1) @binding(2) var<storage, read_write> list_heads: array<atomic<u32>>;
@group(1) @binding(3) var<storage, read_write> list_words: array<atomic<u32>>;
#include "common/list_writer.wgsl"
#if SHADOW_TILES
#include "common/light_shadows.wgsl"
// Per tile: 1 once a shadow-mapped light is in its list.
@group(1) @binding(5) var<storage, read_write> tile_shadowed: array<atomic<u32>>;
#endif

var<workgroup> depth_lo: atomic<u32>;
var<workgroup> depth_hi: atomic<u32>;
var<workgroup> tile_has_geometry: bool;
var<workgroup> tile_frustum: SubFrustum;

@compute @workgroup_size(16, 16)
fn cs(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_index) li: u32, @builtin(workgroup_id) wg: vec3<u32>) {
    if li == 0u {
        atomicStore(&depth_lo, 0x7f7fffffu);
        atomicStore(&depth_hi, 0u);
    }
    workgroupBarrier();
    let size = vec2<u32>(view.size.xy);
    if gid.x < size.x && gid.y < size.y {
        let depth = textureLoad(depth_texture, vec2<i32>(gid.xy), 0).r;
        if depth > 0.0 {
            // Positive floats order like their bit patterns.
            atomicMin(&depth_lo, bitcast<u32>(depth));
            atomicMax(&depth_hi, bitcast<u32>(depth));
        }
    }
    workgroupBarrier();
    let tile = tile_index(view, wg.xy);
    // One invocation builds the tile's sub-frustum; the others read it after the barrier.
    if li == 0u {
        let d_near = bitcast<f32>(atomicLoad(&depth_hi));
        tile_has_geometry = d_near > 0.0;
        if tile_has_geometry {
            let near = view.camera_position.w;
            let p0 = vec2<f32>(wg.xy * TILE);
            tile_frustum = make_sub_frustum(view, p0, p0 + vec2<f32>(f32(TILE)), -near / d_near, -near / bitcast<f32>(atomicLoad(&depth_lo)));
        }
    }
    workgroupBarrier();
    if tile_has_geometry {
        let f = tile_frustum;
        for (var i = li; i < view.light_count; i += TILE * TILE) {
            let sphere = lights[i].cull_sphere;
            if sphere_meets_sub_frustum(f, to_view_space(view, sphere.xyz), sphere.w) {
#if LIST_COUNT
#if SHADOW_TILES
                if has_shadow_map(i) {
                    atomicStore(&tile_shadowed[tile], 1u);
                }
#endif
                count_list_entry(tile, i);
#else
                append_list_entry(tile, i);
#endif
            }
        }
    }
}
