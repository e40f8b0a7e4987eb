// Each light's shadow entry, for the lighting passes and the light-list culling (which
// flags the tiles shadow-mapped lights reach). Mirrors `ShadowPlan::light_shadows`.
struct LightShadow {
    // first map, map count, filter, taps
    map: vec4<u32>,
    // a directional light's cascades: the view depth up to which each is used
    splits: vec4<f32>,
}
@group(0) @binding(5) var<storage, read> light_shadows: array<LightShadow>;

fn has_shadow_map(light: u32) -> bool {
    return light_shadows[light].map.y > 0u;
}
