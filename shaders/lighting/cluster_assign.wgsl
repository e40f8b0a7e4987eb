// Clustered culling, light-centric: each light finds the clusters its bounding sphere
// may touch (its screen rectangle, then in each tile the slices of that tile's depth
// range it spans), tests each, and appends itself. Under SPOT_CONES a spot light also
// tests each cluster against its cone, so a narrow spot lists only the clusters its
// cone can reach, not every one its bounding sphere touches. Under SHADOW_TILES it flags
// the tiles where a shadow-mapped light is listed. It runs twice, counting each
// cluster's entries (LIST_COUNT) and then, with the lists' offsets in the pool known,
// filling them (`common/packed_lists.wgsl`); a cluster the pool cannot hold overflows,
// and the shading pass lights it with every light.
#flags SHADOW_TILES SPOT_CONES LIST_COUNT
#include "common/view.wgsl"
#include "common/lights.wgsl"
#include "common/culling.wgsl"
#include "common/clusters.wgsl"

@group(0) @binding(0) var<uniform> view: View;
// Binding 0 (the depth texture) is part of the shared culling layout but unused here.
@group(1) @binding(1) var<storage, read> lights: array<Light>;
@group(1) @binding(2) var<storage, read_write> list_heads: array<atomic<u32>>;
@group(1) @binding(3) var<storage, read_write> list_words: array<atomic<u32>>;
#include "common/list_writer.wgsl"
@group(1) @binding(4) var<storage, read_write> tile_bounds: array<vec4<f32>>;
#if SHADOW_TILES
#include "common/light_shadows.wgsl"
// Per tile: 1 once a shadow-mapped light is listed in one of its clusters.
@group(1) @binding(5) var<storage, read_write> tile_shadowed: array<atomic<u32>>;
#endif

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
#if SPOT_CONES
    let cone = spot_cone(i);
#endif
#if SHADOW_TILES
    let shadowed = has_shadow_map(i);
#endif
    // The screen rectangle of the sphere's box clipped to the near plane (the part that
    // can be seen), from its corners. A light reaching behind the camera gets a bounded
    // rectangle too rather than the whole screen: lavapipe ends every loop of a shader
    // invocation after 65,535 iterations in all, which whole-screen walks at high
    // resolutions would exceed.
    let zn = min(c.z + r, -near);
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
    // Clamped before the conversion, which is undefined out of range.
    let t0 = vec2<u32>(clamp(px_lo, vec2<f32>(0.0), view.size.xy - 1.0)) / CLUSTER_TILE;
    let t1 = vec2<u32>(clamp(px_hi, vec2<f32>(0.0), view.size.xy - 1.0)) / CLUSTER_TILE;
    // The cluster test of `sphere_meets_sub_frustum`, separated: a tile column's side
    // planes depend on its x edges only, a row's on its y edges, and the box test is a
    // sum of per-axis squared distances. Rows and tiles too far from the centre over the
    // sphere's whole depth interval are skipped before their slices are looked at.
    // Slice boxes are widened by a quarter slice on each side (`cluster_margin`) so that
    // the shading pass's approximate slice lookup never leaves a pixel outside its box.
    let r2 = r * r;
    for (var ty = t0.y; ty <= t1.y; ty++) {
        let y0 = ray_y(f32(ty * CLUSTER_TILE));
        let y1 = ray_y(f32((ty + 1u) * CLUSTER_TILE));
        let ym = ray_y((f32(ty) + 0.5) * f32(CLUSTER_TILE));
        if !inside_edge(vec3<f32>(0.0, 1.0, y0), vec3<f32>(0.0, ym, -1.0), c, r) || !inside_edge(vec3<f32>(0.0, 1.0, y1), vec3<f32>(0.0, ym, -1.0), c, r) {
            continue;
        }
        let row_dy = axis_distance(c.y, y0, y1, -d0, -d1);
        if row_dy * row_dy > r2 {
            continue;
        }
        for (var tx = t0.x; tx <= t1.x; tx++) {
            let x0 = ray_x(f32(tx * CLUSTER_TILE));
            let x1 = ray_x(f32((tx + 1u) * CLUSTER_TILE));
            let xm = ray_x((f32(tx) + 0.5) * f32(CLUSTER_TILE));
            if !inside_edge(vec3<f32>(1.0, 0.0, x0), vec3<f32>(xm, 0.0, -1.0), c, r) || !inside_edge(vec3<f32>(1.0, 0.0, x1), vec3<f32>(xm, 0.0, -1.0), c, r) {
                continue;
            }
            let col_dx = axis_distance(c.x, x0, x1, -d0, -d1);
            if col_dx * col_dx + row_dy * row_dy > r2 {
                continue;
            }
            let b = tile_bounds[ty * dims.x + tx];
            let margin = cluster_margin(b);
            // The sphere's depth interval within the tile's geometry.
            let z0 = max(d0, b.x / margin);
            let z1 = min(d1, b.z * margin);
            if b.z <= 0.0 || z1 < z0 {
                continue;
            }
            let k1 = tile_slice_of(b, z1);
            var k = tile_slice_of(b, z0);
            var start = tile_slice_start(b, k);
            for (; k <= k1; k++) {
                // The next slice starts a constant ratio further (the far bound exactly at the end).
                let next = select(start * b.w, b.z, k + 1u == CLUSTER_SLICES);
                let z_near = -start / margin;
                let z_far = -next * margin;
                start = next;
                let ex = axis_extent(x0, x1, z_near, z_far);
                let ey = axis_extent(y0, y1, z_near, z_far);
                let dz = clamp(c.z, z_far, z_near) - c.z;
                let dy = clamp(c.y, ey.x, ey.y) - c.y;
                let dx = clamp(c.x, ex.x, ex.y) - c.x;
                var hit = dx * dx + dy * dy + dz * dz <= r2;
#if SPOT_CONES
                let box_lo = vec3<f32>(ex.x, ey.x, z_far);
                let box_hi = vec3<f32>(ex.y, ey.y, z_near);
                hit = hit && cone_meets_sphere(cone, 0.5 * (box_lo + box_hi), 0.5 * length(box_hi - box_lo));
#endif
                if hit {
                    let ci = cluster_index(dims, vec3<u32>(tx, ty, k));
#if LIST_COUNT
#if SHADOW_TILES
                    if shadowed {
                        atomicStore(&tile_shadowed[ty * dims.x + tx], 1u);
                    }
#endif
                    count_list_entry(ci, i);
#else
                    append_list_entry(ci, i);
#endif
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

// The extent (lo, hi) along one axis of the box between rays `a` and `b` over view
// depths z_near..z_far (negative).
fn axis_extent(a: f32, b: f32, z_near: f32, z_far: f32) -> vec2<f32> {
    let lo = min(min(a, b) * -z_near, min(a, b) * -z_far);
    let hi = max(max(a, b) * -z_near, max(a, b) * -z_far);
    return vec2<f32>(lo, hi);
}

// Distance along one axis from the centre coordinate `c` to that box's extent.
fn axis_distance(c: f32, a: f32, b: f32, z_near: f32, z_far: f32) -> f32 {
    let e = axis_extent(a, b, z_near, z_far);
    return clamp(c, e.x, e.y) - c;
}

#if SPOT_CONES
// A spot light's cone in view space; `is_cone` false for other lights and for cones of
// 90° or more, which the sphere test alone bounds.
struct Cone {
    apex: vec3<f32>,
    axis: vec3<f32>,
    cos_a: f32,
    sin_a: f32,
    range: f32,
    is_cone: bool,
}

fn spot_cone(i: u32) -> Cone {
    let l = lights[i];
    let cos_a = l.direction_cos_outer.w;
    let is_cone = bitcast<u32>(l.radiance_type.w) == LIGHT_SPOT && cos_a > 0.0;
    let axis = normalize(to_view_space(view, l.direction_cos_outer.xyz));
    let sin_a = sqrt(max(1.0 - cos_a * cos_a, 0.0));
    return Cone(to_view_space(view, l.position_range.xyz), axis, cos_a, sin_a, l.position_range.w, is_cone);
}

// Whether the sphere (centre `s`, radius `radius`) may meet the cone: false only when
// it lies wholly outside. cos_a·|v⊥| − v·axis·sin_a is the distance from the centre to
// the cone's surface where the nearest point is on the surface, and a lower bound on
// it elsewhere; the radius is padded for rounding, relative to the scene's scale.
fn cone_meets_sphere(cone: Cone, s: vec3<f32>, radius: f32) -> bool {
    let v = s - cone.apex;
    let along = dot(v, cone.axis);
    let v2 = dot(v, v);
    let rr = radius * 1.001 + 1e-4 * cone.range;
    let perp = sqrt(max(v2 - along * along, 0.0));
    let outside = cone.cos_a * perp - along * cone.sin_a > rr || along < -rr || v2 > (cone.range + rr) * (cone.range + rr);
    return !(cone.is_cone && outside);
}
#endif
