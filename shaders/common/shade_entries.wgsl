// The fragment entry points of a full-screen lighting pass; the includer defines
// `fn shade_pixel(frag) -> vec4<f32>`. Early tests, forced: where the shadow stencil
// splits the pass, a pixel the stencil rejects must not run the shader at all (nor add
// to the light counters).

// Set in the pipelines drawn behind the geometry-only depth test (`PixelTest::Geometry`),
// where `shade_pixel`'s sky branch is dead: the driver then drops its code, which a SIMD
// driver such as lavapipe would otherwise run for every pixel.
override GEOMETRY_ONLY: bool = false;

@fragment @early_depth_test(force)
fn fs(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    return shade_pixel(frag);
}

// Straight to the output, tonemapped: for frames whose HDR target nothing reads.
@fragment @early_depth_test(force)
fn fs_display(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    return vec4<f32>(display_color(as_hdr_stores(shade_pixel(frag).rgb)), 1.0);
}

// The sky: what `shade_pixel` returns where the G-buffer holds no geometry, drawn there
// by its own early depth test so that the entry points above run on geometry only.
@fragment @early_depth_test(force)
fn fs_sky(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    return sky(frag.xy);
}

@fragment @early_depth_test(force)
fn fs_sky_display(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    return vec4<f32>(display_color(as_hdr_stores(sky(frag.xy).rgb)), 1.0);
}
