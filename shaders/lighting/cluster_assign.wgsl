// Clustered culling, light-centric: each light finds the clusters its bounding sphere
// may touch (screen rectangle × slice range), tests each, and appends itself. Counts go
// past the capacity on overflow so the shading pass can fall back for that cluster.
#include "common/view.wgsl"
#include "common/lights.wgsl"
#include "common/culling.wgsl"
#include "common/clusters.wgsl"

@group(0) @binding(0) var<uniform> view: View;
// Binding 0 (the depth texture) is part of the shared culling layout but unused here.
@group(1) @binding(1) var<storage, read> lights: array<Light>;
@group(1) @binding(2) var<storage, read_write> cluster_counts: array<atomic<u32>>;
@group(1) @binding(3) var<storage, read_write> cluster_lights: array<u32>;

@compute @workgroup_size(64)
fn cs(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if i >= view.light_count {
        return;
    }
    let near = view.camera_position.w;
    let sphere = lights[i].cull_sphere;
    let c = to_view_space(view, sphere.xyz);
    let r = sphere.w;
    // Distances along the view axis covered by the sphere, clipped to the visible range.
    let d0 = max(-c.z - r, near);
    let d1 = min(-c.z + r, view.depth_bounds.x);
    if d1 < d0 {
        return;
    }
    let dims = cluster_dims(view);
    var t0 = vec2<u32>(0u);
    var t1 = dims.xy - vec2<u32>(1u);
    if -c.z - r > near {
        // In front of the near plane: bound its projection by the box's corners at the nearest depth.
        let zn = -(-c.z - r);
        var lo = vec2<f32>(1e30);
        var hi = vec2<f32>(-1e30);
        for (var k = 0u; k < 4u; k++) {
            let xy = c.xy + r * vec2<f32>(select(-1.0, 1.0, (k & 1u) != 0u), select(-1.0, 1.0, (k & 2u) != 0u));
            for (var z = 0u; z < 2u; z++) {
                let zz = select(zn, c.z - r, z == 1u);
                let ndc = xy * view.projection.xy / -zz;
                lo = min(lo, ndc);
                hi = max(hi, ndc);
            }
        }
        let px_lo = vec2<f32>((lo.x + 1.0) * 0.5, (1.0 - hi.y) * 0.5) * view.size.xy;
        let px_hi = vec2<f32>((hi.x + 1.0) * 0.5, (1.0 - lo.y) * 0.5) * view.size.xy;
        if px_hi.x < 0.0 || px_hi.y < 0.0 || px_lo.x >= view.size.x || px_lo.y >= view.size.y {
            return;
        }
        t0 = vec2<u32>(max(px_lo, vec2<f32>(0.0))) / CLUSTER_TILE;
        t1 = min(vec2<u32>(max(px_hi, vec2<f32>(0.0))) / CLUSTER_TILE, dims.xy - vec2<u32>(1u));
    }
    let k0 = slice_of(view, d0);
    let k1 = slice_of(view, d1);
    for (var k = k0; k <= k1; k++) {
        let z_near = -slice_start(view, k);
        let z_far = -slice_start(view, k + 1u);
        for (var ty = t0.y; ty <= t1.y; ty++) {
            for (var tx = t0.x; tx <= t1.x; tx++) {
                let p0 = vec2<f32>(vec2<u32>(tx, ty) * CLUSTER_TILE);
                let f = make_sub_frustum(view, p0, p0 + vec2<f32>(f32(CLUSTER_TILE)), z_near, z_far);
                if sphere_meets_sub_frustum(f, c, r) {
                    let ci = cluster_index(dims, vec3<u32>(tx, ty, k));
                    let slot = atomicAdd(&cluster_counts[ci], 1u);
                    if slot < CLUSTER_CAPACITY {
                        cluster_lights[ci * CLUSTER_CAPACITY + slot] = i;
                    }
                }
            }
        }
    }
}
