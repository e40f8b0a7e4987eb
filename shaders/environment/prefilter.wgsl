// The environment prefilter (`src/render/passes/environment.rs`): one dispatch per mip of
// the specular cube, one invocation per texel of all six faces. Mip 0 is the mirror
// (the equirect sampled along the texel's direction); mip m > 0 integrates the GGX lobe
// of perceptual roughness m / (mips - 1) around the texel's direction (n = v = r, Karis
// 2013) by `params.samples` Hammersley samples, each read from the source mip whose
// texels cover the sample's solid angle (filtered importance sampling, Křivánek and
// Colbert 2008), so that few samples give a smooth result. The sample count is bounded
// (lavapipe ends an invocation's loops after 65,535 iterations).
//
// Under CUBE_SOURCE the source is a cube with mips (a reflection probe's capture,
// `src/render/passes/probes.rs`) instead of the equirect; `source_texels` is then
// 3 pi size^2, so that the texel solid angle below is a cube texel's, 4 pi / (6 size^2).
// The same entry point with roughness 0 and a one-mip source view builds the capture's
// mips (a texel centre of mip m reads the mean of its four mip m - 1 texels).
#flags CUBE_SOURCE

struct Params {
    // side of this mip's faces
    size: u32,
    samples: u32,
    roughness: f32,
    // width * height of the source's level 0
    source_texels: f32,
}

#if CUBE_SOURCE
@group(0) @binding(0) var source: texture_cube<f32>;
#else
@group(0) @binding(0) var source: texture_2d<f32>;
#endif
@group(0) @binding(1) var source_sampler: sampler;
@group(0) @binding(2) var<uniform> params: Params;
@group(0) @binding(3) var cube_mip: texture_storage_2d_array<rgba16float, write>;

const PI: f32 = 3.14159265358979;

// The direction through texel coordinates `uv` in [0, 1]² of cube face `face`, in the
// order and orientation the cube-map sampling of WGSL uses (+X, -X, +Y, -Y, +Z, -Z).
fn cube_direction(face: u32, uv: vec2<f32>) -> vec3<f32> {
    let a = uv * 2.0 - 1.0;
    var d: vec3<f32>;
    switch face {
        case 0u: { d = vec3<f32>(1.0, -a.y, -a.x); }
        case 1u: { d = vec3<f32>(-1.0, -a.y, a.x); }
        case 2u: { d = vec3<f32>(a.x, 1.0, a.y); }
        case 3u: { d = vec3<f32>(a.x, -1.0, -a.y); }
        case 4u: { d = vec3<f32>(a.x, -a.y, 1.0); }
        default: { d = vec3<f32>(-a.x, -a.y, -1.0); }
    }
    return normalize(d);
}

// `environment::direction_to_uv`.
fn equirect_uv(d: vec3<f32>) -> vec2<f32> {
    return vec2<f32>(atan2(d.z, d.x) / (2.0 * PI) + 0.5, acos(clamp(d.y, -1.0, 1.0)) / PI);
}

// Source radiance along unit `d` at mip `lod`.
// (alpha: 1 for the equirect, a capture's sky visibility for a cube; filtered alike).
fn fetch(d: vec3<f32>, lod: f32) -> vec4<f32> {
#if CUBE_SOURCE
    return textureSampleLevel(source, source_sampler, d, lod);
#else
    return textureSampleLevel(source, source_sampler, equirect_uv(d), lod);
#endif
}

fn hammersley(i: u32, n: u32) -> vec2<f32> {
    return vec2<f32>((f32(i) + 0.5) / f32(n), f32(reverseBits(i)) * 2.3283064365386963e-10);
}

@compute @workgroup_size(8, 8, 1)
fn cs(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= params.size || id.y >= params.size {
        return;
    }
    let n = cube_direction(id.z, (vec2<f32>(id.xy) + 0.5) / f32(params.size));
    var color = vec4<f32>(0.0);
    if params.roughness <= 0.0 {
        color = fetch(n, 0.0);
    } else {
        let alpha = params.roughness * params.roughness;
        let a2 = alpha * alpha;
        let up = select(vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(0.0, 1.0, 0.0), abs(n.y) < 0.999);
        let t = normalize(cross(up, n));
        let b = cross(n, t);
        // Solid angle of a level-0 texel at the equator: (2 pi / w) (pi / h) (see above for
        // a cube).
        let texel_omega = 2.0 * PI * PI / params.source_texels;
        var sum = vec4<f32>(0.0);
        var weight = 0.0;
        for (var i = 0u; i < params.samples; i += 1u) {
            let xi = hammersley(i, params.samples);
            let cos_h = sqrt((1.0 - xi.x) / (1.0 + (a2 - 1.0) * xi.x));
            let sin_h = sqrt(max(1.0 - cos_h * cos_h, 0.0));
            let phi = 2.0 * PI * xi.y;
            let h = t * (sin_h * cos(phi)) + b * (sin_h * sin(phi)) + n * cos_h;
            let l = 2.0 * dot(n, h) * h - n;
            let n_dot_l = dot(n, l);
            if n_dot_l > 0.0 {
                let dn = cos_h * cos_h * (a2 - 1.0) + 1.0;
                // pdf of l: D(h) (n.h) / (4 v.h), and v.h = n.h here.
                let pdf = a2 / (PI * dn * dn) / 4.0;
                let sample_omega = 1.0 / (f32(params.samples) * pdf);
                let lod = max(0.5 * log2(sample_omega / texel_omega) + 1.0, 0.0);
                sum += fetch(l, lod) * n_dot_l;
                weight += n_dot_l;
            }
        }
        color = sum / max(weight, 1e-6);
    }
    textureStore(cube_mip, vec2<i32>(id.xy), i32(id.z), color);
}
