// HDR radiance to the output's display colour: exposure, the view's tonemap, then sRGB unless
// the target format encodes it. Shared by the tonemap pass and the lighting passes that
// write the output directly (`fs_display`, when nothing reads the HDR target). The
// includer declares `view`.
#include "common/color.wgsl"

fn encode_output(c: vec3<f32>) -> vec3<f32> {
    if ENCODE_SRGB {
        return linear_to_srgb(c);
    }
    return c;
}

// Radiance as the f16 HDR target would hold it, so that a frame looks the same whether
// its lighting pass tonemaps or the tonemap pass does: f16's 10 mantissa bits, rounded
// toward zero and clamped to its largest finite value, as lavapipe stores (Vulkan
// allows either rounding; drivers that round to nearest are one f16 step apart at most).
fn as_hdr_stores(c: vec3<f32>) -> vec3<f32> {
    let t = bitcast<vec3<f32>>(bitcast<vec3<u32>>(c) & vec3<u32>(0xFFFFE000u));
    return min(t, vec3<f32>(65504.0));
}

fn display_color(hdr: vec3<f32>) -> vec3<f32> {
    return encode_output(tonemap(hdr * view.ambient_exposure.a, view.tonemap));
}
