// Full-screen shading from per-tile or per-cluster light lists. The including file
// defines `LIST_CAPACITY` and `fn list_of(px, depth) -> u32`. A count above the
// capacity marks an overflowing list: its pixels loop over every light. The list loop
// and that one together stay far below lavapipe's 65,535 loop iterations per shader
// invocation (see `add_every_light`).
@group(1) @binding(6) var<storage, read> list_counts: array<u32>;
@group(1) @binding(7) var<storage, read> list_lights: array<u32>;

@fragment
fn fs(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let px = vec2<i32>(frag.xy);
    let depth = textureLoad(depth_texture, px, 0);
    if depth <= 0.0 {
        return background();
    }
    var sh = begin_shading(px, frag.xy, depth);
    let list = list_of(px, depth);
    let count = list_counts[list];
    if count <= LIST_CAPACITY {
        for (var k = 0u; k < count; k++) {
            add_light(&sh, list_lights[list * LIST_CAPACITY + k]);
        }
    } else {
        add_every_light(&sh);
    }
    return finish_shading(sh);
}
