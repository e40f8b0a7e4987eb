// Counts the HDR target's pixels whose colour holds a NaN or an infinity. Tested on
// the bits (all-ones exponent), since WGSL lets a compiler assume floats are finite.

@group(0) @binding(0) var hdr: texture_2d<f32>;
@group(0) @binding(1) var<storage, read_write> count: atomic<u32>;

fn nonfinite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) == 0x7f800000u;
}

@compute @workgroup_size(8, 8)
fn cs(@builtin(global_invocation_id) id: vec3<u32>) {
    let size = textureDimensions(hdr);
    if (id.x >= size.x || id.y >= size.y) {
        return;
    }
    let c = textureLoad(hdr, vec2<i32>(id.xy), 0);
    if (nonfinite(c.r) || nonfinite(c.g) || nonfinite(c.b)) {
        atomicAdd(&count, 1u);
    }
}
