// Inputs every deferred lighting method reads; the shading itself is `common/shade.wgsl`.
#flags LIGHTMAPS
#include "common/shade.wgsl"

@group(0) @binding(0) var<uniform> view: View;
#include "common/display.wgsl"
@group(1) @binding(0) var albedo_texture: texture_2d<f32>;
@group(1) @binding(1) var normal_material_texture: texture_2d<u32>;
@group(1) @binding(2) var depth_texture: texture_2d<f32>;
@group(1) @binding(10) var surface_texture: texture_2d<f32>;
// Emitted radiance of textured emitters; a black 1×1 stand-in unless `view.flags.x`
// says the G-buffer has the target.
@group(1) @binding(11) var emission_texture: texture_2d<f32>;
// Screen-space ambient occlusion (`passes::ssao`); a stand-in unless `view.flags.x`
// bit 2 says the frame computed it.
@group(1) @binding(12) var ao_texture: texture_2d<f32>;
// A uniform buffer: SIMD drivers gather from uniform buffers faster than from storage
// (lavapipe's lighting pass: about 5 ms of 40 at 720p).
@group(1) @binding(3) var<uniform> materials: array<Material, MATERIAL_CAPACITY>;
@group(1) @binding(4) var<storage, read> lights: array<Light>;
#if LIGHTMAPS
// The G-buffer's baked target: rgb lightmap irradiance, a 1 where lightmapped.
@group(1) @binding(8) var baked_texture: texture_2d<f32>;
#endif

// The G-buffer sample at `px` (depth > 0), with emissive and ambient light already added.
fn begin_shading(px: vec2<i32>, frag_xy: vec2<f32>, depth: f32) -> Shading {
    let albedo = textureLoad(albedo_texture, px, 0);
    let packed = textureLoad(normal_material_texture, px, 0).r;
    let rm = textureLoad(surface_texture, px, 0).rg;
    if (view.flags.x & 4u) != 0u {
        screen_occlusion = textureLoad(ao_texture, px, 0).r;
    }
    var sh = shading_from_surface(decode_albedo(albedo.rgb), albedo.a, rm, unpack_normal(packed), unpack_material(packed), frag_xy, depth);
#if LIGHTMAPS
    apply_baked(&sh, textureLoad(baked_texture, px, 0), packed);
#endif
    if (view.flags.x & 1u) != 0u {
        sh.color += textureLoad(emission_texture, px, 0).rgb;
    }
    return sh;
}
