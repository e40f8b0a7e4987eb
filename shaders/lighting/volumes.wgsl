// Deferred lighting by light volumes. A full-screen base pass writes emissive, ambient
// and the unbounded (directional) lights; then each bounded light's bounding sphere is
// rasterised as an instanced mesh circumscribing it, and every covered pixel shades
// that one light into the HDR target with additive blending.
#include "common/deferred.wgsl"
#include "common/fullscreen.wgsl"

// [0]: number of unbounded lights, then their indices; then one light index per volume
// instance (the draws' first_instance points past the unbounded ones).
@group(1) @binding(6) var<storage, read> volume_lights: array<u32>;

@fragment
fn base_fs(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let px = vec2<i32>(frag.xy);
    let depth = textureLoad(depth_texture, px, 0).r;
    if depth <= 0.0 {
        return sky(frag.xy);
    }
    var sh = begin_shading(px, frag.xy, depth);
    let n = volume_lights[0];
    for (var k = 0u; k < n; k++) {
        add_light(&sh, volume_lights[1u + k]);
    }
    return additive_output(sh);
}

struct VolumeOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) @interpolate(flat) light: u32,
}

// `position` is a vertex of the circumscribing unit mesh; it is placed in view space
// straight from the camera-relative sphere, which keeps precision far from the origin.
@vertex
fn volume_vs(@location(0) position: vec3<f32>, @builtin(instance_index) instance: u32) -> VolumeOut {
    let light = volume_lights[instance];
    let sphere = lights[light].cull_sphere;
    let v = to_view_space(view, sphere.xyz + position * sphere.w);
    var out: VolumeOut;
    // Reverse-Z, infinite far: z_clip = near, w = -z_view.
    out.clip = vec4<f32>(v.x * view.projection.x, v.y * view.projection.y, view.camera_position.w, -v.z);
    out.light = light;
    return out;
}

@fragment
fn volume_fs(in: VolumeOut) -> @location(0) vec4<f32> {
    let px = vec2<i32>(in.clip.xy);
    let depth = textureLoad(depth_texture, px, 0).r;
    if depth <= 0.0 {
        // Background behind a front face: nothing to light, nothing counted.
        return vec4<f32>(0.0);
    }
    var sh = begin_shading(px, in.clip.xy, depth);
    // Emissive and ambient came from the base pass; add only this light.
    sh.color = vec3<f32>(0.0);
    add_light(&sh, in.light);
    return additive_output(sh);
}
