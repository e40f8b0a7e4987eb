// Shadow-map depth pass: every caster drawn into one light's map (a spot light, a
// point-light face or a cascade). Positions are made camera-relative before the
// projection, like the lighting passes see them, which keeps precision far from the origin.

struct ShadowView {
    // camera-relative position (w = 1) to the map's reverse-Z clip space
    clip_from_camera: mat4x4<f32>,
    // xyz camera position in world space
    camera: vec4<f32>,
}

@group(0) @binding(0) var<uniform> shadow_view: ShadowView;
@group(0) @binding(1) var<storage, read> casters: array<mat4x4<f32>>;

@vertex
fn vs(@location(0) position: vec3<f32>, @builtin(instance_index) instance: u32) -> @builtin(position) vec4<f32> {
    let m = casters[instance];
    let rel = (m * vec4<f32>(position, 0.0)).xyz + (m[3].xyz - shadow_view.camera.xyz);
    return shadow_view.clip_from_camera * vec4<f32>(rel, 1.0);
}
