// Deferred lighting: every G-buffer sample loops over every light.
#include "common/view.wgsl"
#include "common/material.wgsl"
#include "common/gbuffer.wgsl"
#include "common/brdf.wgsl"
#include "common/lights.wgsl"
#include "common/fullscreen.wgsl"

@group(0) @binding(0) var<uniform> view: View;
@group(1) @binding(0) var albedo_texture: texture_2d<f32>;
@group(1) @binding(1) var normal_material_texture: texture_2d<u32>;
@group(1) @binding(2) var depth_texture: texture_depth_2d;
@group(1) @binding(3) var<storage, read> materials: array<Material>;
@group(1) @binding(4) var<storage, read> lights: array<Light>;

@fragment
fn fs(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let px = vec2<i32>(frag.xy);
    let depth = textureLoad(depth_texture, px, 0);
    if depth <= 0.0 {
        return vec4<f32>(view.background.rgb, 1.0);
    }
    let albedo = textureLoad(albedo_texture, px, 0).rgb;
    let packed = textureLoad(normal_material_texture, px, 0).r;
    let n = unpack_normal(packed);
    let mat = materials[min(unpack_material(packed), view.material_count - 1u)];
    let p = camera_relative_position(view, view_position_from_depth(view, frag.xy, depth));
    let s = make_surface(albedo, mat.params.x, mat.emissive_roughness.a, n, normalize(-p));
    var color = mat.emissive_roughness.rgb + s.diffuse_color * view.ambient_exposure.rgb;
    for (var i = 0u; i < view.light_count; i++) {
        // Only the position is loaded for the range test; most lights fail it.
        let pr = lights[i].position_range;
        let d = pr.xyz - p;
        if dot(d, d) >= pr.w * pr.w {
            continue;
        }
        let inc = light_incidence(lights[i], p);
        color += brdf_cos(s, inc.l) * inc.irradiance;
    }
    return vec4<f32>(color, 1.0);
}
