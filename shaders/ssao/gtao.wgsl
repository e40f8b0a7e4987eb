// Horizon-based ambient occlusion (GTAO, Jimenez et al. 2016, in the style of XeGTAO).
// Per pixel, `ao.slices` screen-space directions, each the slice plane through the
// view vector; along it `ao.steps` depth samples on either side find the highest
// horizon within the world-space radius R, and the cosine-weighted visibility between
// the two horizons is integrated in closed form. Averaged over slices it is the
// visibility `frame::AmbientOcclusion` defines (depth-buffer occluders, taken as solid
// behind). It runs at half resolution: texel h stands for full-resolution pixel 2h,
// whose depth and normal it reads, and it samples the full-resolution depth. A 4×4
// texel pattern rotates the slices and offsets the steps; the denoise pass averages
// the pattern out. While the camera and the scene hold still, each frame turns the
// pattern by an R2 step and the result is blended into the previous frame's
// (`ao.history_weight`, history in `ao_texture`): a running average over many more
// directions and step offsets than one frame searches. Writes (visibility, the pixel's
// depth) for the denoise, the upsample and the next frame.
#include "common/ao_inputs.wgsl"

fn interleaved(px: vec2<i32>) -> vec2<f32> {
    // 4×4 Bayer order for the slice rotation, a different permutation for the steps
    let x = u32(px.x) & 3u;
    let y = u32(px.y) & 3u;
    let bayer = array<u32, 16>(0u, 8u, 2u, 10u, 12u, 4u, 14u, 6u, 3u, 11u, 1u, 9u, 15u, 7u, 13u, 5u);
    let i = bayer[y * 4u + x];
    let j = (i * 7u + 3u) & 15u;
    return (vec2<f32>(f32(i), f32(j)) + 0.5) / 16.0;
}

fn visibility(px: vec2<i32>, h: vec2<i32>, depth: f32) -> f32 {
    let p = ao_position(px, depth);
    let n = ao_normal(px);
    let v = normalize(-p);
    let size = vec2<i32>(view.size.xy);
    let centre = vec2<f32>(px) + 0.5;
    // pixels per metre at this depth
    let radius_px = ao.radius * 0.5 * view.size.y * view.projection.y / max(-p.z, 1e-6);
    // R2 sequence offsets (Roberts 2018): frame 0 is the plain pattern
    let turn = f32(ao.frame) * vec2<f32>(0.7548776662, 0.5698402910);
    let noise = fract(interleaved(h) + turn);
    let slices = max(ao.slices, 1u);
    let steps = max(ao.steps, 1u);
    var sum = 0.0;
    for (var s = 0u; s < slices; s += 1u) {
        let phi = (f32(s) + noise.x) * AO_PI / f32(slices);
        // screen direction (y down) and the same direction in view space (y up)
        let omega = vec2<f32>(cos(phi), sin(phi));
        let dir = vec3<f32>(omega.x, -omega.y, 0.0);
        let ortho = normalize(dir - dot(dir, v) * v);
        let axis = cross(ortho, v);
        let proj_n = n - axis * dot(n, axis);
        let proj_len = length(proj_n);
        let cos_n = clamp(dot(proj_n, v) / max(proj_len, 1e-6), -1.0, 1.0);
        let angle_n = select(-1.0, 1.0, dot(ortho, proj_n) >= 0.0) * acos(cos_n);
        // the tangent plane: the lowest horizon either side
        let low_pos = cos(angle_n + AO_HALF_PI);
        let low_neg = cos(angle_n - AO_HALF_PI);
        var cos_pos = low_pos;
        var cos_neg = low_neg;
        for (var j = 0u; j < steps; j += 1u) {
            // linear spacing: finer near the centre (t²) undersamples foreshortened
            // occluders (a ceiling seen from below) and measured worse against the reference
            let t = (f32(j) + noise.y) / f32(steps);
            // at least one half-resolution texel (2 pixels) from the centre
            let offset = omega * mix(2.0, max(radius_px, 2.0), t);
            for (var side = 0u; side < 2u; side += 1u) {
                let along = select(-1.0, 1.0, side == 0u);
                let q = vec2<i32>(floor(centre + along * offset));
                let inside = all(q >= vec2<i32>(0)) && all(q < size) && any(q != px);
                let qd = textureLoad(depth_texture, clamp(q, vec2<i32>(0), size - 1), 0).r;
                let delta = ao_position(q, max(qd, 1e-30)) - p;
                let dist = length(delta);
                var weight = clamp((ao.radius - dist) / ao.falloff, 0.0, 1.0);
                weight = select(0.0, weight, inside && qd > 0.0 && dist > 1e-6);
                let c = dot(delta, v) / max(dist, 1e-6);
                if side == 0u {
                    cos_pos = max(cos_pos, mix(low_pos, c, weight));
                } else {
                    cos_neg = max(cos_neg, mix(low_neg, c, weight));
                }
            }
        }
        // horizon angles from v, positive towards `ortho`, within the hemisphere
        let h_neg = angle_n + max(-acos(cos_neg) - angle_n, -AO_HALF_PI);
        let h_pos = angle_n + min(acos(cos_pos) - angle_n, AO_HALF_PI);
        let sin_n = sin(angle_n);
        let arc_neg = (cos_n + 2.0 * h_neg * sin_n - cos(2.0 * h_neg - angle_n)) * 0.25;
        let arc_pos = (cos_n + 2.0 * h_pos * sin_n - cos(2.0 * h_pos - angle_n)) * 0.25;
        sum += proj_len * (arc_neg + arc_pos);
    }
    return clamp(sum / f32(slices), 0.0, 1.0);
}

@fragment
fn fs(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let h = vec2<i32>(frag.xy);
    let px = min(h * 2, vec2<i32>(view.size.xy) - 1);
    let depth = textureLoad(depth_texture, px, 0).r;
    if depth <= 0.0 {
        return vec4<f32>(1.0, 0.0, 0.0, 1.0);
    }
    var v = visibility(px, h, depth);
    if ao.history_weight < 1.0 {
        // the same surface last frame (the camera is still, so the same depth)
        let last = textureLoad(ao_texture, h, 0).rg;
        if last.y == depth {
            v = mix(last.x, v, ao.history_weight);
        }
    }
    return vec4<f32>(v, depth, 0.0, 1.0);
}
