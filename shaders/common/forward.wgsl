// Bindings and the fragment surface shared by the forward passes. Same vertex stage,
// instance and material data as the G-buffer pass; shading is `common/shade.wgsl`.
// Their entry points force the depth test before the shader: the counters (a storage
// write) would otherwise make the driver test late and shade hidden fragments too.
#flags ALPHA_MASK
#include "common/instance.wgsl"
#include "common/shade.wgsl"
#include "common/color.wgsl"

@group(0) @binding(0) var<uniform> view: View;
@group(1) @binding(0) var<storage, read> instances: array<Instance>;
@group(1) @binding(3) var<storage, read> materials: array<Material>;
@group(1) @binding(4) var<storage, read> lights: array<Light>;

// The fragment's surface as the deferred methods read it back from the G-buffer: albedo,
// occlusion, roughness and metallic go through the G-buffer's 8-bit encodings and the
// normal through its 11+11-bit packing, so forward and deferred differ by nothing but
// summation order (and emission, which forward adds here). The position is rebuilt from
// the pixel centre and depth exactly as deferred does. Under ALPHA_MASK fragments below
// the material's cutoff are discarded.
fn forward_shading(in: VertexOut, front: bool) -> Shading {
    let s = instance_surface(in, front);
#if ALPHA_MASK
    if s.base.a < maps.emissive_cutoff.a {
        discard;
    }
#endif
    return surface_shading(s, in);
}

// `forward_shading` of an evaluated surface (the transparency pass also needs its alpha).
fn surface_shading(s: SurfaceSample, in: VertexOut) -> Shading {
    var albedo = decode_albedo(encode_albedo(s.base.rgb));
    var q = round(vec3<f32>(s.occlusion, s.roughness, s.metallic) * 255.0) / 255.0;
    var n = unpack_normal(pack_normal_material(s.normal, in.material));
    if (view.flags.x & 2u) != 0u {
        albedo = clamp(s.base.rgb, vec3<f32>(0.0), vec3<f32>(1.0));
        q = vec3<f32>(s.occlusion, s.roughness, s.metallic);
        n = normalize(s.normal);
    }
    var sh = shading_from_surface(albedo, q.x, q.yz, n, in.material, in.clip.xy, in.clip.z);
    sh.color += s.emission;
    return sh;
}

#if ALPHA_MASK
// Depth-only passes of alpha-tested draws: discard what the colour passes discard.
@fragment
fn fs_alpha_test(in: VertexOut, @builtin(front_facing) front: bool) {
    if instance_surface(in, front).base.a < maps.emissive_cutoff.a {
        discard;
    }
}
#endif
