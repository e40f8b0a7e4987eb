// Static-depth restore: copies one block of the static-depth atlas (the depth of a shadow
// map's static casters, kept apart) into the same block of the shadow atlas, before the
// map's dynamic casters are drawn over it. wgpu copies depth only as whole
// subresources, so the copy is a draw: a triangle over the block's viewport writing each
// texel's stored depth as its fragment depth (exact: a Depth32Float texel is an f32).

@group(0) @binding(0) var static_depth: texture_depth_2d;

@vertex
fn vs(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let uv = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4<f32>(uv * 2.0 - 1.0, 0.0, 1.0);
}

// The same texel of the static page: blocks sit at the same place in both atlases.
@fragment
fn fs(@builtin(position) p: vec4<f32>) -> @builtin(frag_depth) f32 {
    return textureLoad(static_depth, vec2<i32>(p.xy), 0);
}
