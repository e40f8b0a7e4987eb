//! The one place shaders are loaded: WGSL sources are embedded at build time,
//! `#include "file"` pulls in shared code once, and `#if FLAG` / `#else` / `#endif`
//! select variants.

use std::collections::BTreeSet;

macro_rules! sources {
    ($($path:literal),* $(,)?) => {
        &[$(($path, include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/shaders/", $path)))),*]
    };
}

/// Every WGSL file, by path relative to `shaders/`.
pub const SOURCES: &[(&str, &str)] = sources!(
    "common/view.wgsl",
    "common/fullscreen.wgsl",
    "common/gbuffer.wgsl",
    "common/material.wgsl",
    "common/brdf.wgsl",
    "common/lights.wgsl",
    "common/color.wgsl",
    "common/counters.wgsl",
    "common/display.wgsl",
    "common/shade.wgsl",
    "common/deferred.wgsl",
    "common/instance.wgsl",
    "common/culling.wgsl",
    "common/clusters.wgsl",
    "common/tiles.wgsl",
    "common/list_shade.wgsl",
    "common/packed_lists.wgsl",
    "common/shade_entries.wgsl",
    "common/forward.wgsl",
    "common/shadows.wgsl",
    "common/light_shadows.wgsl",
    "shadows/depth.wgsl",
    "shadows/stencil.wgsl",
    "gbuffer/gbuffer.wgsl",
    "forward/forward.wgsl",
    "forward/forward_lists.wgsl",
    "forward/multipass.wgsl",
    "lighting/deferred.wgsl",
    "lighting/tiled.wgsl",
    "lighting/tiled_shade.wgsl",
    "lighting/cluster_assign.wgsl",
    "lighting/cluster_bounds.wgsl",
    "lighting/clustered.wgsl",
    "lighting/volumes.wgsl",
    "lighting/volumes_resolve.wgsl",
    "tonemap/tonemap.wgsl",
    "debug/debug_view.wgsl",
);

/// A shader entry file plus the flags that select its variant.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct ShaderVariant {
    pub path: &'static str,
    pub flags: &'static [&'static str],
}

impl ShaderVariant {
    pub const fn new(path: &'static str, flags: &'static [&'static str]) -> Self {
        ShaderVariant { path, flags }
    }

    pub fn label(&self) -> String {
        if self.flags.is_empty() {
            self.path.to_string()
        } else {
            format!("{}[{}]", self.path, self.flags.join(","))
        }
    }
}

/// Lighting shaders built with every flag combination of `passes::lighting_flag_sets`.
pub const LIGHTING_SHADERS: &[&str] = &[
    "forward/forward.wgsl",
    "forward/multipass.wgsl",
    "lighting/deferred.wgsl",
    "lighting/tiled_shade.wgsl",
    "lighting/clustered.wgsl",
    "lighting/volumes.wgsl",
];

/// Every variant any pass can build; the naga validation test walks this list.
pub fn all_variants() -> Vec<ShaderVariant> {
    let mut v = vec![
        ShaderVariant::new("gbuffer/gbuffer.wgsl", &[]),
        super::passes::gbuffer::VARIANT_UNTEXTURED,
        super::passes::gbuffer::VARIANT_LIGHTMAPS,
        super::passes::gbuffer::VARIANT_LIGHTMAPS_UNTEXTURED,
        super::passes::gbuffer::VARIANT_LIGHTMAPPED,
        super::passes::gbuffer::VARIANT_LIGHTMAPPED_BICUBIC,
        ShaderVariant::new("lighting/cluster_assign.wgsl", &[]),
        ShaderVariant::new("lighting/cluster_assign.wgsl", &["SPOT_CONES"]),
        ShaderVariant::new("lighting/cluster_assign.wgsl", &["SHADOW_TILES"]),
        ShaderVariant::new(
            "lighting/cluster_assign.wgsl",
            &["SPOT_CONES", "SHADOW_TILES"],
        ),
        ShaderVariant::new("lighting/tiled.wgsl", &["SHADOW_TILES"]),
        ShaderVariant::new("lighting/cluster_bounds.wgsl", &[]),
        ShaderVariant::new("lighting/tiled.wgsl", &[]),
        ShaderVariant::new("tonemap/tonemap.wgsl", &[]),
        ShaderVariant::new("tonemap/tonemap.wgsl", &["HEAT_COUNTS"]),
        ShaderVariant::new("lighting/volumes_resolve.wgsl", &[]),
        ShaderVariant::new("debug/debug_view.wgsl", &[]),
        ShaderVariant::new("shadows/depth.wgsl", &[]),
        ShaderVariant::new("shadows/stencil.wgsl", &[]),
    ];
    for path in LIGHTING_SHADERS {
        for flags in super::passes::lighting_flag_sets(None) {
            v.push(ShaderVariant::new(path, flags));
        }
    }
    for path in super::passes::LIGHTMAP_SHADERS {
        for flags in super::passes::lighting_flag_sets(None) {
            v.push(ShaderVariant::new(
                path,
                super::passes::with_lightmaps(flags),
            ));
        }
    }
    for variant in 0..super::passes::forward_lists::VARIANTS {
        for lighting in 0..super::passes::lighting_flag_sets(None).len() {
            v.push(ShaderVariant::new(
                super::passes::forward_lists::PATH,
                super::passes::forward_lists::list_flags(variant, lighting),
            ));
        }
    }
    v
}

/// Why a shader source could not be assembled.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ShaderError {
    #[error("shader file `{0}` is not in the shader library")]
    UnknownFile(String),
    #[error("{file}:{line}: {message}")]
    Preprocess {
        file: String,
        line: usize,
        message: String,
    },
}

fn lookup(path: &str) -> Result<std::borrow::Cow<'static, str>, ShaderError> {
    let embedded = SOURCES
        .iter()
        .find(|(p, _)| *p == path)
        .map(|(_, s)| *s)
        .ok_or_else(|| ShaderError::UnknownFile(path.into()))?;
    // Shader development without rebuilding: LAMPLIGHT_SHADER_DIR=shaders reads the
    // files from disk (falling back to the embedded copy when one cannot be read).
    if let Some(dir) = std::env::var_os("LAMPLIGHT_SHADER_DIR") {
        if let Ok(s) = std::fs::read_to_string(std::path::Path::new(&dir).join(path)) {
            return Ok(s.into());
        }
    }
    Ok(embedded.into())
}

/// The variant's full WGSL after includes and conditionals.
pub fn assemble(variant: &ShaderVariant) -> Result<String, ShaderError> {
    let mut out = String::new();
    let mut included = BTreeSet::new();
    expand(variant.path, variant.flags, &mut included, &mut out)?;
    Ok(out)
}

fn expand(
    path: &str,
    flags: &[&str],
    included: &mut BTreeSet<String>,
    out: &mut String,
) -> Result<(), ShaderError> {
    if !included.insert(path.to_string()) {
        return Ok(());
    }
    let src = lookup(path)?;
    // Stack of (this branch active, any branch of this #if taken).
    let mut stack: Vec<(bool, bool)> = Vec::new();
    let err = |line: usize, message: &str| ShaderError::Preprocess {
        file: path.into(),
        line: line + 1,
        message: message.into(),
    };
    for (n, line) in src.lines().enumerate() {
        let t = line.trim();
        let active = stack.iter().all(|s| s.0);
        if let Some(flag) = t.strip_prefix("#if ") {
            let on = flags.contains(&flag.trim());
            stack.push((on, on));
        } else if t == "#else" {
            let top = stack
                .last_mut()
                .ok_or_else(|| err(n, "#else without #if"))?;
            *top = (!top.1, true);
        } else if t == "#endif" {
            stack.pop().ok_or_else(|| err(n, "#endif without #if"))?;
        } else if let Some(rest) = t.strip_prefix("#include ") {
            if active {
                let inc = rest.trim().trim_matches('"');
                expand(inc, flags, included, out)?;
            }
        } else if t.starts_with('#') {
            return Err(err(n, "unknown directive"));
        } else if active {
            out.push_str(line);
            out.push('\n');
        }
    }
    if !stack.is_empty() {
        return Err(err(src.lines().count(), "#if without #endif"));
    }
    Ok(())
}

/// Creates a shader module for a variant. Panics only on a library bug, which the
/// validation test rules out for every listed variant.
/// Where the device lacks `SHADER_EARLY_DEPTH_TEST`, `@early_depth_test(force)` is
/// dropped: the image is the same, but shaders with side effects (the light counters)
/// may then also run for fragments that fail the depth test.
pub fn create_module(device: &wgpu::Device, variant: &ShaderVariant) -> wgpu::ShaderModule {
    let mut source = assemble(variant).unwrap_or_else(|e| panic!("shader library: {e}"));
    if !device
        .features()
        .contains(wgpu::Features::SHADER_EARLY_DEPTH_TEST)
    {
        source = source.replace(" @early_depth_test(force)", "");
    }
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(variant.path),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn includes_are_expanded_once() {
        let s = assemble(&ShaderVariant::new("lighting/deferred.wgsl", &[])).unwrap();
        assert_eq!(s.matches("struct View {").count(), 1);
        assert!(!s.contains("#include"));
    }

    #[test]
    fn unknown_include_is_an_error() {
        assert_eq!(
            lookup("nope.wgsl").map(|s| s.into_owned()),
            Err(ShaderError::UnknownFile("nope.wgsl".into()))
        );
    }
}
