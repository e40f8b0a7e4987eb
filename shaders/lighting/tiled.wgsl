// Tiled deferred: one workgroup per 16×16 tile finds the tile's depth bounds, culls
// every light against the tile's sub-frustum into shared memory, then shades its pixels
// from that list. A tile whose list overflows shades with every light (never drops one).
#include "common/deferred.wgsl"
#include "common/culling.wgsl"

const TILE: u32 = 16u;
const TILE_CAPACITY: u32 = 1024u;

@group(1) @binding(6) var hdr_out: texture_storage_2d<rgba16float, write>;

var<workgroup> depth_lo: atomic<u32>;
var<workgroup> depth_hi: atomic<u32>;
var<workgroup> tile_count: atomic<u32>;
var<workgroup> tile_lights: array<u32, TILE_CAPACITY>;

@compute @workgroup_size(16, 16)
fn cs(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_index) li: u32, @builtin(workgroup_id) wg: vec3<u32>) {
    if li == 0u {
        atomicStore(&depth_lo, 0x7f7fffffu);
        atomicStore(&depth_hi, 0u);
        atomicStore(&tile_count, 0u);
    }
    workgroupBarrier();
    let size = vec2<u32>(view.size.xy);
    let inside = gid.x < size.x && gid.y < size.y;
    var depth = 0.0;
    if inside {
        depth = textureLoad(depth_texture, vec2<i32>(gid.xy), 0);
    }
    if depth > 0.0 {
        // Positive floats order like their bit patterns.
        atomicMin(&depth_lo, bitcast<u32>(depth));
        atomicMax(&depth_hi, bitcast<u32>(depth));
    }
    workgroupBarrier();
    let d_far = bitcast<f32>(atomicLoad(&depth_lo));
    let d_near = bitcast<f32>(atomicLoad(&depth_hi));
    if d_near > 0.0 {
        let near = view.camera_position.w;
        let p0 = vec2<f32>(wg.xy * TILE);
        let f = make_sub_frustum(view, p0, p0 + vec2<f32>(f32(TILE)), -near / d_near, -near / d_far);
        for (var i = li; i < view.light_count; i += TILE * TILE) {
            let sphere = lights[i].cull_sphere;
            if sphere_meets_sub_frustum(f, to_view_space(view, sphere.xyz), sphere.w) {
                let k = atomicAdd(&tile_count, 1u);
                if k < TILE_CAPACITY {
                    tile_lights[k] = i;
                }
            }
        }
    }
    workgroupBarrier();
    let count = atomicLoad(&tile_count);
    if !inside {
        return;
    }
    let px = vec2<i32>(gid.xy);
    if depth <= 0.0 {
        textureStore(hdr_out, px, background());
        return;
    }
    var sh = begin_shading(px, vec2<f32>(gid.xy) + 0.5, depth);
    if count <= TILE_CAPACITY {
        for (var k = 0u; k < count; k++) {
            add_light(&sh, tile_lights[k]);
        }
    } else {
        for (var i = 0u; i < view.light_count; i++) {
            add_light(&sh, i);
        }
    }
    textureStore(hdr_out, px, finish_shading(sh));
}
