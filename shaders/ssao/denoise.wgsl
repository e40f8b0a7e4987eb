// Spatial bilateral denoise of the half-resolution GTAO image: a 5×5 tent (edge taps
// at half weight, so every phase of the 4×4 sample pattern counts once on a flat
// surface), each tap weighted by how close it lies to the pixel's tangent plane: taps
// across a silhouette drop out. No normal weight: AO is continuous across a crease,
// and lavapipe pays for every tap's normal decode. Writes (visibility, depth).
#include "common/ao_inputs.wgsl"

@fragment
fn fs(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let h = vec2<i32>(frag.xy);
    let centre = textureLoad(ao_texture, h, 0);
    if centre.g <= 0.0 {
        return vec4<f32>(1.0, 0.0, 0.0, 1.0);
    }
    let half_size = vec2<i32>(textureDimensions(ao_texture));
    let px = min(h * 2, vec2<i32>(view.size.xy) - 1);
    let p = ao_position(px, centre.g);
    let n = ao_normal(px);
    // plane distance that halves a tap's weight: a fraction of R, and of the pixel
    // footprint so distant surfaces still blur
    let tolerance = 0.05 * ao.radius + 0.008 * -p.z;
    var sum = 0.0;
    var total = 0.0;
    for (var y = -2; y <= 2; y += 1) {
        for (var x = -2; x <= 2; x += 1) {
            let q = clamp(h + vec2<i32>(x, y), vec2<i32>(0), half_size - 1);
            let tap = textureLoad(ao_texture, q, 0);
            let tent = select(1.0, 0.5, abs(x) == 2) * select(1.0, 0.5, abs(y) == 2);
            let plane = abs(dot(n, ao_position(q * 2, max(tap.g, 1e-30)) - p)) / tolerance;
            let w = select(0.0, tent / (1.0 + plane * plane), tap.g > 0.0);
            sum += w * tap.r;
            total += w;
        }
    }
    return vec4<f32>(sum / total, centre.g, 0.0, 1.0);
}
