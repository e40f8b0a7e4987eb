// Image-based light from the frame's environment map (`src/environment.rs`, prefiltered
// by `src/render/passes/environment.rs`): diffuse irradiance from nine SH coefficients,
// specular from the prefiltered cube (perceptual roughness r reads mip r * max_mip) times
// the split-sum BRDF table, with multiple-scattering energy compensation (Fdez-Agüera
// 2019, Turquin 2019: specular scaled by 1 + f0 (1 / (A + B) - 1)). Only variants built
// with ENVIRONMENT include this file. Mirrors `passes::environment::EnvironmentUniform`.
struct EnvironmentUniform {
    // Irradiance SH9 divided by pi (radiance a white Lambertian reflects), intensity in.
    sh: array<vec4<f32>, 9>,
    // x intensity (sky and specular), y the cube's last mip, z compensation on (1) / off (0)
    params: vec4<f32>,
}

#include "common/ibl.wgsl"

@group(0) @binding(16) var<uniform> environment: EnvironmentUniform;
@group(0) @binding(17) var environment_cube: texture_cube<f32>;

// E / pi at unit normal `n`: the basis of `environment::sh9_basis`.
fn environment_irradiance(n: vec3<f32>) -> vec3<f32> {
    let c = environment.sh;
    let e = c[0].rgb * 0.282095
        + c[1].rgb * (0.488603 * n.y) + c[2].rgb * (0.488603 * n.z) + c[3].rgb * (0.488603 * n.x)
        + c[4].rgb * (1.092548 * n.x * n.y) + c[5].rgb * (1.092548 * n.y * n.z)
        + c[6].rgb * (0.315392 * (3.0 * n.z * n.z - 1.0)) + c[7].rgb * (1.092548 * n.x * n.z)
        + c[8].rgb * (0.546274 * (n.x * n.x - n.y * n.y));
    return max(e, vec3<f32>(0.0));
}

// Radiance seen along unit direction `d` (the sky).
fn environment_sky(d: vec3<f32>) -> vec3<f32> {
    return textureSampleLevel(environment_cube, ibl_sampler, d, 0.0).rgb * environment.params.x;
}

// The directional albedo of the specular lobe, compensated as the environment says.
fn environment_specular_albedo(s: Surface) -> vec3<f32> {
    return ibl_specular_albedo(s, environment.params.z);
}

// The prefiltered sky around unit direction `r` at perceptual `roughness`.
fn environment_radiance(r: vec3<f32>, roughness: f32) -> vec3<f32> {
    return textureSampleLevel(environment_cube, ibl_sampler, r, roughness * environment.params.y).rgb * environment.params.x;
}

// Prefiltered radiance around the mirror direction, times the specular albedo `albedo`
// and the specular occlusion derived from `occlusion`.
fn environment_specular(s: Surface, albedo: vec3<f32>, occlusion: f32) -> vec3<f32> {
    let roughness = sqrt(s.alpha);
    let r = reflect(-s.v, s.n);
    return environment_radiance(r, roughness) * albedo * specular_occlusion(s.n_dot_v, occlusion, roughness);
}

// What the environment adds to a surface: diffuse irradiance on what the specular lobe
// leaves, times `occlusion`, plus the specular image-based light.
fn environment_light(s: Surface, occlusion: f32) -> vec3<f32> {
    let albedo = environment_specular_albedo(s);
    let diffuse = s.diffuse_color * (vec3<f32>(1.0) - albedo) * environment_irradiance(s.n) * occlusion;
    return diffuse + environment_specular(s, albedo, occlusion);
}
