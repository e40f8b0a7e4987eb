// The HUD overlay: the display image so far with lines of text in a dark box.
// `text` holds one character code per cell, MAX_COLS (the row stride) per row;
// `atlas` the glyph coverage bytes, packed four to a u32.

#include "common/fullscreen.wgsl"

struct Hud {
    origin: vec2<u32>,
    cell: vec2<u32>,
    // Columns and rows in use.
    grid: vec2<u32>,
    scale: u32,
    glyphs: u32,
}

const ROW_STRIDE: u32 = 120u;
const PAD: i32 = 5;

@group(0) @binding(0) var display_in: texture_2d<f32>;
@group(0) @binding(1) var<uniform> hud: Hud;
@group(0) @binding(2) var<storage, read> text: array<u32>;
@group(0) @binding(3) var<storage, read> atlas: array<u32>;

fn coverage(code: u32, g: vec2<u32>) -> f32 {
    if code < 32u || code >= 32u + hud.glyphs {
        return 0.0;
    }
    let i = (code - 32u) * hud.cell.x * hud.cell.y + g.y * hud.cell.x + g.x;
    let byte = (atlas[i / 4u] >> ((i % 4u) * 8u)) & 255u;
    return f32(byte) / 255.0;
}

@fragment
fn fs(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    let p = vec2<i32>(pos.xy);
    var c = textureLoad(display_in, p, 0);
    let s = i32(hud.scale);
    let size = vec2<i32>(hud.grid * hud.cell) * s;
    let o = vec2<i32>(hud.origin);
    let lo = o - vec2<i32>(PAD * s);
    let hi = o + size + vec2<i32>(PAD * s);
    if any(p < lo) || any(p >= hi) {
        return c;
    }
    c = vec4<f32>(c.rgb * 0.3, c.a);
    let q = p - o;
    if any(q < vec2<i32>(0)) || any(q >= size) {
        return c;
    }
    let t = vec2<u32>(q / s);
    let cell = t / hud.cell;
    let code = text[cell.y * ROW_STRIDE + cell.x];
    let a = coverage(code, t % hud.cell);
    return vec4<f32>(mix(c.rgb, vec3<f32>(1.0, 0.93, 0.75), a), c.a);
}
