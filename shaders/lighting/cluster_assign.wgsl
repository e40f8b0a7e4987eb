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
    // The cluster test of `sphere_meets_sub_frustum`, separated: a tile column's side
    // planes depend on its x edges only, a row's on its y edges, and the box test is a
    // sum of per-axis squared distances, so each factor is computed once per loop level.
    let r2 = r * r;
    for (var k = k0; k <= k1; k++) {
        let z_near = -slice_start(view, k);
        let z_far = -slice_start(view, k + 1u);
        let dz = clamp(c.z, z_far, z_near) - c.z;
        let left_z = r2 - dz * dz;
        if left_z < 0.0 {
            continue;
        }
        for (var ty = t0.y; ty <= t1.y; ty++) {
            let y0 = ray_y(f32(ty * CLUSTER_TILE));
            let y1 = ray_y(f32((ty + 1u) * CLUSTER_TILE));
            let ym = ray_y((f32(ty) + 0.5) * f32(CLUSTER_TILE));
            if !inside_edge(vec3<f32>(0.0, 1.0, y0), vec3<f32>(0.0, ym, -1.0), c, r) || !inside_edge(vec3<f32>(0.0, 1.0, y1), vec3<f32>(0.0, ym, -1.0), c, r) {
                continue;
            }
            let dy = axis_distance(c.y, y0, y1, z_near, z_far);
            let left_yz = left_z - dy * dy;
            if left_yz < 0.0 {
                continue;
            }
            for (var tx = t0.x; tx <= t1.x; tx++) {
                let x0 = ray_x(f32(tx * CLUSTER_TILE));
                let x1 = ray_x(f32((tx + 1u) * CLUSTER_TILE));
                let xm = ray_x((f32(tx) + 0.5) * f32(CLUSTER_TILE));
                if !inside_edge(vec3<f32>(1.0, 0.0, x0), vec3<f32>(xm, 0.0, -1.0), c, r) || !inside_edge(vec3<f32>(1.0, 0.0, x1), vec3<f32>(xm, 0.0, -1.0), c, r) {
                    continue;
                }
                let dx = axis_distance(c.x, x0, x1, z_near, z_far);
                if dx * dx <= left_yz {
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

// View-space x (y) of the view ray through pixel column x (row y), at z = -1.
fn ray_x(x: f32) -> f32 {
    return (x * view.size.z * 2.0 - 1.0) / view.projection.x;
}

fn ray_y(y: f32) -> f32 {
    return (1.0 - y * view.size.w * 2.0) / view.projection.y;
}

// Whether the sphere reaches the inner side of the plane through the eye with normal
// direction `n` (either sign), the inner side being where `inside` lies.
fn inside_edge(n_in: vec3<f32>, inside: vec3<f32>, c: vec3<f32>, r: f32) -> bool {
    let n = normalize(n_in);
    let p = select(n, -n, dot(n, inside) < 0.0);
    return dot(p, c) >= -r;
}

// Distance along one axis from the centre coordinate `c` to the cluster box's extent
// between rays `a` and `b` over view depths z_near..z_far (negative).
fn axis_distance(c: f32, a: f32, b: f32, z_near: f32, z_far: f32) -> f32 {
    let lo = min(min(a, b) * -z_near, min(a, b) * -z_far);
    let hi = max(max(a, b) * -z_near, max(a, b) * -z_far);
    return clamp(c, lo, hi) - c;
}
