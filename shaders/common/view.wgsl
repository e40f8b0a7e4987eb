// The per-view uniform shared by every pass. Mirrors `render::gpu_types::ViewUniform`.
struct View {
    clip_from_world: mat4x4<f32>,
    world_from_view: mat4x4<f32>,
    view_from_world: mat4x4<f32>,
    // xyz camera position, w near plane distance
    camera_position: vec4<f32>,
    // rgb uniform ambient radiance, a exposure multiplier (auto exposure copies its
    // result here on the GPU before the tonemap)
    ambient_exposure: vec4<f32>,
    // rgb background radiance
    background: vec4<f32>,
    // width, height, 1/width, 1/height
    size: vec4<f32>,
    // x: clip_from_view[0][0], y: clip_from_view[1][1]
    projection: vec4<f32>,
    light_count: u32,
    debug_view: u32,
    // the tonemap operator, the index in `Tonemap::ALL`
    tonemap: u32,
    material_count: u32,
    // x: distance to the farthest visible geometry, y: to the nearest (cluster slicing)
    depth_bounds: vec4<f32>,
    // x bit 0: the G-buffer has the emission target; bit 1: forward passes shade the exact
    // surface, not its G-buffer encoding; bit 2: the frame computed screen-space AO
    flags: vec4<u32>,
}

// Whether the shader encodes its display output to sRGB (the output's format does not).
// A pipeline constant rather than a uniform: lavapipe runs both sides of a branch.
override ENCODE_SRGB: bool = false;

const DEBUG_FINAL: u32 = 0u;
const DEBUG_ALBEDO: u32 = 1u;
const DEBUG_NORMAL: u32 = 2u;
const DEBUG_DEPTH: u32 = 3u;
const DEBUG_MATERIAL_ID: u32 = 4u;
const DEBUG_LIGHT_HEATMAP: u32 = 5u;
const DEBUG_AO: u32 = 6u;

// View-space position of a pixel centre from its reverse-Z, infinite-far depth (depth > 0).
fn view_position_from_depth(view: View, pixel: vec2<f32>, depth: f32) -> vec3<f32> {
    let ndc = vec2<f32>(pixel.x * view.size.z * 2.0 - 1.0, 1.0 - pixel.y * view.size.w * 2.0);
    let z = -view.camera_position.w / depth;
    return vec3<f32>(ndc.x * -z / view.projection.x, ndc.y * -z / view.projection.y, z);
}

// World position relative to the camera, which keeps precision far from the origin.
fn camera_relative_position(view: View, view_pos: vec3<f32>) -> vec3<f32> {
    return (view.world_from_view * vec4<f32>(view_pos, 0.0)).xyz;
}

// View-space direction through a pixel-space point, at z = -1.
fn view_ray(view: View, pixel: vec2<f32>) -> vec3<f32> {
    let ndc = vec2<f32>(pixel.x * view.size.z * 2.0 - 1.0, 1.0 - pixel.y * view.size.w * 2.0);
    return vec3<f32>(ndc.x / view.projection.x, ndc.y / view.projection.y, -1.0);
}

// A camera-relative point or sphere centre in view space.
fn to_view_space(view: View, p: vec3<f32>) -> vec3<f32> {
    return (view.view_from_world * vec4<f32>(p, 0.0)).xyz;
}
