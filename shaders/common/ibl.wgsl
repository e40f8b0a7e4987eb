// What the environment's and the reflection probes' image-based light share: the
// sampler, the split-sum BRDF table (`passes::environment`, bindings 18 and 19 of the
// view group, always bound), the compensated specular albedo and specular occlusion.

@group(0) @binding(18) var ibl_sampler: sampler;
// rg: the split sum's scale A and bias B, by (n.v, perceptual roughness).
@group(0) @binding(19) var ibl_brdf: texture_2d<f32>;

// Specular occlusion from ambient occlusion `ao` (Lagarde and de Rousiers 2014).
fn specular_occlusion(n_dot_v: f32, ao: f32, roughness: f32) -> f32 {
    return clamp(pow(n_dot_v + ao, exp2(-16.0 * roughness - 1.0)) - 1.0 + ao, 0.0, 1.0);
}

// The directional albedo of the specular lobe, with multiple-scattering compensation
// scaled by `compensation` (1 on, 0 off): what the specular image-based light takes,
// and what the diffuse term no longer gets.
fn ibl_specular_albedo(s: Surface, compensation: f32) -> vec3<f32> {
    let ab = textureSampleLevel(ibl_brdf, ibl_sampler, vec2<f32>(s.n_dot_v, sqrt(s.alpha)), 0.0).rg;
    let single = s.f0 * ab.x + ab.y;
    let scale = vec3<f32>(1.0) + s.f0 * (1.0 / max(ab.x + ab.y, 1e-4) - 1.0) * compensation;
    return single * scale;
}
