// Material-ID G-buffer packing. Mirrors `render::gbuffer` (tested there).
#include "common/color.wgsl"

// Albedo is stored sRGB-encoded in an Rgba8Unorm target, encoded and decoded here
// rather than by an sRGB format: the shader's rounding is exact (k / 255 survives the
// unorm store), so the forward methods, which round the same way, get the very albedo
// deferred reads back. Drivers' own sRGB conversions differ by an LSB here and there.
fn encode_albedo(linear: vec3<f32>) -> vec3<f32> {
    return round(linear_to_srgb(clamp(linear, vec3<f32>(0.0), vec3<f32>(1.0))) * 255.0) / 255.0;
}

fn decode_albedo(stored: vec3<f32>) -> vec3<f32> {
    return srgb_to_linear(round(stored * 255.0) / 255.0);
}
const NORMAL_BITS: u32 = 11u;
const MATERIAL_BITS: u32 = 10u;

fn sign_not_zero(v: vec2<f32>) -> vec2<f32> {
    return select(vec2<f32>(-1.0), vec2<f32>(1.0), v >= vec2<f32>(0.0));
}

fn oct_encode(n_in: vec3<f32>) -> vec2<f32> {
    let n = n_in / (abs(n_in.x) + abs(n_in.y) + abs(n_in.z));
    if n.z >= 0.0 {
        return n.xy;
    }
    return (vec2<f32>(1.0) - abs(n.yx)) * sign_not_zero(n.xy);
}

fn oct_decode(e: vec2<f32>) -> vec3<f32> {
    var n = vec3<f32>(e.x, e.y, 1.0 - abs(e.x) - abs(e.y));
    let t = max(-n.z, 0.0);
    n.x += select(t, -t, n.x >= 0.0);
    n.y += select(t, -t, n.y >= 0.0);
    return normalize(n);
}

fn pack_normal_material(n: vec3<f32>, material: u32) -> u32 {
    let mask = (1u << NORMAL_BITS) - 1u;
    let e = clamp(oct_encode(n) * 0.5 + 0.5, vec2<f32>(0.0), vec2<f32>(1.0));
    let q = vec2<u32>(round(e * f32(mask)));
    let id = min(material, (1u << MATERIAL_BITS) - 1u);
    return q.x | (q.y << NORMAL_BITS) | (id << (2u * NORMAL_BITS));
}

fn unpack_normal(p: u32) -> vec3<f32> {
    let mask = (1u << NORMAL_BITS) - 1u;
    let e = vec2<f32>(f32(p & mask), f32((p >> NORMAL_BITS) & mask)) / f32(mask) * 2.0 - 1.0;
    return oct_decode(e);
}

fn unpack_material(p: u32) -> u32 {
    return p >> (2u * NORMAL_BITS);
}
