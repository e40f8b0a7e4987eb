// Conservative sphere tests against view-space boxes and screen-space sub-frusta,
// shared by tiled and clustered culling.

fn sphere_meets_aabb(c: vec3<f32>, r: f32, lo: vec3<f32>, hi: vec3<f32>) -> bool {
    let q = clamp(c, lo, hi) - c;
    return dot(q, q) <= r * r;
}

fn inward_plane(a: vec3<f32>, b: vec3<f32>, inside: vec3<f32>) -> vec3<f32> {
    let n = normalize(cross(a, b));
    return select(n, -n, dot(n, inside) < 0.0);
}

// The sub-frustum through pixel rectangle [p0, p1] between view depths z_near > z_far (negative z).
struct SubFrustum {
    planes: array<vec3<f32>, 4>,
    lo: vec3<f32>,
    hi: vec3<f32>,
}

fn make_sub_frustum(view: View, p0: vec2<f32>, p1: vec2<f32>, z_near: f32, z_far: f32) -> SubFrustum {
    let d00 = view_ray(view, p0);
    let d10 = view_ray(view, vec2<f32>(p1.x, p0.y));
    let d01 = view_ray(view, vec2<f32>(p0.x, p1.y));
    let d11 = view_ray(view, p1);
    let mid = view_ray(view, 0.5 * (p0 + p1));
    var f: SubFrustum;
    f.planes = array<vec3<f32>, 4>(inward_plane(d00, d01, mid), inward_plane(d10, d11, mid), inward_plane(d00, d10, mid), inward_plane(d01, d11, mid));
    // The box of the eight corners (rays scale with distance -z).
    let xy_lo = min(min(d00.xy, d10.xy), min(d01.xy, d11.xy));
    let xy_hi = max(max(d00.xy, d10.xy), max(d01.xy, d11.xy));
    let lo_xy = min(xy_lo * -z_near, xy_lo * -z_far);
    let hi_xy = max(xy_hi * -z_near, xy_hi * -z_far);
    f.lo = vec3<f32>(lo_xy, z_far);
    f.hi = vec3<f32>(hi_xy, z_near);
    return f;
}

fn sphere_meets_sub_frustum(f: SubFrustum, c: vec3<f32>, r: f32) -> bool {
    for (var k = 0u; k < 4u; k++) {
        if dot(f.planes[k], c) < -r {
            return false;
        }
    }
    return sphere_meets_aabb(c, r, f.lo, f.hi);
}
