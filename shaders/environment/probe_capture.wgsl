// One face of a reflection probe's capture (`src/render/passes/probes.rs`): the face
// view's HDR radiance, mirrored left to right (a right-handed camera's image is the
// mirror of a cube face as WGSL samples it), into layer `face` of the capture cube's
// mip 0, with alpha 1 where the face sees the sky (no geometry: the reverse-Z depth is
// still its clear value 0) and 0 where it sees the scene, so that the prefiltered
// cube's last mip holds, in alpha, the cosine-weighted sky visibility around a normal.
// Non-finite texels become 0, so a NaN never spreads through the prefilter.

struct Params {
    size: u32,
    face: u32,
    pad0: u32,
    pad1: u32,
}

@group(0) @binding(0) var hdr: texture_2d<f32>;
@group(0) @binding(1) var<uniform> params: Params;
@group(0) @binding(2) var cube_face: texture_storage_2d_array<rgba16float, write>;
@group(0) @binding(3) var depth: texture_depth_2d;

@compute @workgroup_size(8, 8, 1)
fn cs(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= params.size || id.y >= params.size {
        return;
    }
    let src = vec2<i32>(i32(params.size - 1u - id.x), i32(id.y));
    let c = textureLoad(hdr, src, 0).rgb;
    let sky = select(0.0, 1.0, textureLoad(depth, src, 0) <= 0.0);
    // NaN fails every comparison; infinities and negatives are clamped.
    let ok = c >= vec3<f32>(0.0) & c <= vec3<f32>(65000.0);
    let v = select(vec3<f32>(0.0), c, ok);
    textureStore(cube_face, vec2<i32>(id.xy), i32(params.face), vec4<f32>(v, sky));
}
