// Metallic-roughness BRDF: GGX normal distribution, height-correlated Smith visibility,
// Schlick Fresnel, Lambert diffuse. Mirrors `shading::brdf`.
const PI: f32 = 3.14159265358979;
const MIN_ROUGHNESS: f32 = 0.045;

struct Surface {
    diffuse_color: vec3<f32>,
    f0: vec3<f32>,
    alpha: f32,
    n: vec3<f32>,
    v: vec3<f32>,
    // Per-surface factors of every light's evaluation, computed once: max(n.v, 1e-4),
    // alpha^2, the view term of the Smith visibility, diffuse_color / pi.
    n_dot_v: f32,
    a2: f32,
    lambda_v: f32,
    diffuse_over_pi: vec3<f32>,
}

fn make_surface(base_color: vec3<f32>, metallic: f32, roughness: f32, n: vec3<f32>, v: vec3<f32>) -> Surface {
    let r = clamp(roughness, MIN_ROUGHNESS, 1.0);
    let alpha = r * r;
    let a2 = alpha * alpha;
    let n_dot_v = max(dot(n, v), 1e-4);
    let diffuse_color = base_color * (1.0 - metallic);
    return Surface(
        diffuse_color, mix(vec3<f32>(0.04), base_color, metallic), alpha, n, v,
        n_dot_v, a2, sqrt(n_dot_v * n_dot_v * (1.0 - a2) + a2), diffuse_color / PI,
    );
}

// Reflected radiance per unit irradiance arriving from direction `l`, times cos(theta_l).
fn brdf_cos(s: Surface, l: vec3<f32>) -> vec3<f32> {
    let n_dot_l = dot(s.n, l);
    if n_dot_l <= 0.0 {
        return vec3<f32>(0.0);
    }
    return brdf_cos_at(s, n_dot_l, normalize(l + s.v));
}

// `brdf_cos` without its branch, for SIMD drivers that run both sides of one: the
// clamped cosine zeroes the result where it would return early, and the half vector is
// normalised safely for l = -v.
fn brdf_cos_unbranched(s: Surface, l: vec3<f32>) -> vec3<f32> {
    let lv = l + s.v;
    return brdf_cos_at(s, max(dot(s.n, l), 0.0), lv * inverseSqrt(max(dot(lv, lv), 1e-12)));
}

// The BRDF times the cosine `n_dot_l` (>= 0) for the unit half vector `h`.
fn brdf_cos_at(s: Surface, n_dot_l: f32, h: vec3<f32>) -> vec3<f32> {
    let n_dot_h = max(dot(s.n, h), 0.0);
    let v_dot_h = max(dot(s.v, h), 0.0);
    let dn = n_dot_h * n_dot_h * (s.a2 - 1.0) + 1.0;
    let d = s.a2 / (PI * dn * dn);
    let vis = 0.5 / (n_dot_l * s.lambda_v + s.n_dot_v * sqrt(n_dot_l * n_dot_l * (1.0 - s.a2) + s.a2));
    let m = 1.0 - v_dot_h;
    let m2 = m * m;
    let f = s.f0 + (vec3<f32>(1.0) - s.f0) * (m2 * m2 * m);
    let diffuse = (vec3<f32>(1.0) - f) * s.diffuse_over_pi;
    return (diffuse + d * vis * f) * n_dot_l;
}
