// Tonemapping and sRGB transfer. Mirrors `shading::tonemap`.
fn tonemap_aces(x: vec3<f32>) -> vec3<f32> {
    // Narkowicz 2015 fit of the ACES filmic curve.
    let y = (x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14);
    return clamp(y, vec3<f32>(0.0), vec3<f32>(1.0));
}

// AgX base look (the common polynomial fit). Mirrors `shading::tonemap_agx`.
fn tonemap_agx(x: vec3<f32>) -> vec3<f32> {
    let min_ev = -12.473931;
    let max_ev = 4.026069;
    let inset = mat3x3<f32>(
        0.84247906, 0.042328242, 0.042375655,
        0.0784336, 0.8784686, 0.0784336,
        0.079223745, 0.07916613, 0.87914297,
    );
    let outset = mat3x3<f32>(
        1.196879, -0.052896852, -0.052971635,
        -0.09802088, 1.1519031, -0.09804345,
        -0.09902974, -0.09896118, 1.1510737,
    );
    let v = max(inset * max(x, vec3<f32>(0.0)), vec3<f32>(1e-10));
    let t = (clamp(log2(v), vec3<f32>(min_ev), vec3<f32>(max_ev)) - min_ev) / (max_ev - min_ev);
    let t2 = t * t;
    let t4 = t2 * t2;
    let p = max(15.5 * t4 * t2 - 40.14 * t4 * t + 31.96 * t4 - 6.868 * t2 * t + 0.4298 * t2 + 0.1191 * t - 0.00232, vec3<f32>(0.0));
    return min(pow(max(outset * p, vec3<f32>(0.0)), vec3<f32>(2.2)), vec3<f32>(1.0));
}

// Khronos PBR Neutral. Mirrors `shading::tonemap_pbr_neutral`.
fn tonemap_pbr_neutral(color: vec3<f32>) -> vec3<f32> {
    let start = 0.8 - 0.04;
    let desaturation = 0.15;
    var c = max(color, vec3<f32>(0.0));
    let x = min(c.r, min(c.g, c.b));
    let offset = select(0.04, x - 6.25 * x * x, x < 0.08);
    c -= offset;
    let peak = max(c.r, max(c.g, c.b));
    if peak < start {
        return min(c, vec3<f32>(1.0));
    }
    let d = 1.0 - start;
    let new_peak = 1.0 - d * d / (peak + d - start);
    c *= new_peak / peak;
    let g = 1.0 - 1.0 / (desaturation * (peak - new_peak) + 1.0);
    return min(mix(c, vec3<f32>(new_peak), g), vec3<f32>(1.0));
}

// The operator `op` (the index in `Tonemap::ALL`: ACES, AgX, PBR Neutral, clamp).
fn tonemap(x: vec3<f32>, op: u32) -> vec3<f32> {
    switch op {
        case 1u: { return tonemap_agx(x); }
        case 2u: { return tonemap_pbr_neutral(x); }
        case 3u: { return clamp(x, vec3<f32>(0.0), vec3<f32>(1.0)); }
        default: { return tonemap_aces(x); }
    }
}

fn linear_to_srgb(c: vec3<f32>) -> vec3<f32> {
    let lo = c * 12.92;
    let hi = 1.055 * pow(c, vec3<f32>(1.0 / 2.4)) - 0.055;
    return select(hi, lo, c <= vec3<f32>(0.0031308));
}

fn srgb_to_linear(c: vec3<f32>) -> vec3<f32> {
    let lo = c / 12.92;
    let hi = pow((c + 0.055) / 1.055, vec3<f32>(2.4));
    return select(hi, lo, c <= vec3<f32>(0.04045));
}
