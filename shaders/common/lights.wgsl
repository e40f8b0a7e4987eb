// Punctual lights. Mirrors `render::gpu_types::GpuLight` and `shading::light_incidence`.
const LIGHT_POINT: u32 = 0u;
const LIGHT_SPOT: u32 = 1u;
const LIGHT_DIRECTIONAL: u32 = 2u;

struct Light {
    // xyz position relative to the camera, w range
    position_range: vec4<f32>,
    // rgb colour * intensity, w type
    radiance_type: vec4<f32>,
    // xyz direction the light travels, w cos(outer angle)
    direction_cos_outer: vec4<f32>,
    // x cos(inner angle), y 1 if the light is baked into the lightmaps
    params: vec4<f32>,
    // bounding sphere of the light's volume: xyz centre relative to the camera, w radius
    cull_sphere: vec4<f32>,
}

// What shading reads of a light: `Light` without its culling sphere. The uniform light
// table (LIGHT_UBO variants) holds these for the first LIGHT_UBO_CAPACITY lights.
struct ShadeLight {
    position_range: vec4<f32>,
    radiance_type: vec4<f32>,
    direction_cos_outer: vec4<f32>,
    params: vec4<f32>,
}

// 64 KiB: the uniform binding size every device guarantees.
const LIGHT_UBO_CAPACITY: u32 = 1024u;

struct LightTable {
    lights: array<ShadeLight, LIGHT_UBO_CAPACITY>,
}

// Smooth window reaching exactly zero at the range: (1 - (d/r)^4)^2, clamped.
fn range_window(dist2: f32, range: f32) -> f32 {
    let x = dist2 / (range * range);
    let w = clamp(1.0 - x * x, 0.0, 1.0);
    return w * w;
}

struct Incidence {
    // unit vector from the surface towards the light
    l: vec3<f32>,
    // irradiance on a surface facing the light
    irradiance: vec3<f32>,
}

// `p` is relative to the camera, like the light positions.
fn light_incidence(light: Light, p: vec3<f32>) -> Incidence {
    let ty = bitcast<u32>(light.radiance_type.w);
    if ty == LIGHT_DIRECTIONAL {
        return Incidence(-light.direction_cos_outer.xyz, light.radiance_type.rgb);
    }
    let to_light = light.position_range.xyz - p;
    let dist2 = max(dot(to_light, to_light), 1e-8);
    let l = to_light * inverseSqrt(dist2);
    var atten = range_window(dist2, light.position_range.w) / max(dist2, 1e-4);
    if ty == LIGHT_SPOT {
        let cos_outer = light.direction_cos_outer.w;
        let cos_inner = light.params.x;
        let t = clamp((dot(-l, light.direction_cos_outer.xyz) - cos_outer) / max(cos_inner - cos_outer, 1e-4), 0.0, 1.0);
        atten *= t * t;
    }
    return Incidence(l, light.radiance_type.rgb * atten);
}
