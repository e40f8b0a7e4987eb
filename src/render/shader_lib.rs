//! The one place shaders are loaded: WGSL sources are embedded at build time,
//! `#include "file"` pulls in shared code once, and `#if FLAG` / `#else` / `#endif`
//! select variants. A file names the flags it tests on a `#flags A B ...` line; an
//! `#if` of a name it does not declare, or a variant flag no file of the shader
//! declares, is an error (a misspelt flag is never silently false).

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
    "common/list_writer.wgsl",
    "common/shade_entries.wgsl",
    "common/forward.wgsl",
    "common/shadows.wgsl",
    "common/light_shadows.wgsl",
    "shadows/depth.wgsl",
    "shadows/stencil.wgsl",
    "shadows/restore.wgsl",
    "gbuffer/gbuffer.wgsl",
    "gbuffer/occlusion.wgsl",
    "gbuffer/hiz.wgsl",
    "forward/forward.wgsl",
    "forward/forward_lists.wgsl",
    "forward/multipass.wgsl",
    "lighting/deferred.wgsl",
    "lighting/tiled.wgsl",
    "lighting/tiled_shade.wgsl",
    "lighting/cluster_assign.wgsl",
    "lighting/cluster_bounds.wgsl",
    "lighting/list_offsets.wgsl",
    "lighting/clustered.wgsl",
    "lighting/volumes.wgsl",
    "lighting/volumes_resolve.wgsl",
    "tonemap/tonemap.wgsl",
    "post/fxaa.wgsl",
    "common/luma.wgsl",
    "post/mlaa.wgsl",
    "tonemap/auto_exposure.wgsl",
    "debug/nonfinite_count.wgsl",
    "debug/debug_view.wgsl",
    "hud/hud.wgsl",
    "common/ao_inputs.wgsl",
    "ssao/gtao.wgsl",
    "ssao/denoise.wgsl",
    "ssao/upsample.wgsl",
    "transparent/transparent.wgsl",
    "transparent/oit_composite.wgsl",
    "common/environment.wgsl",
    "environment/prefilter.wgsl",
    "common/ibl.wgsl",
    "common/probes.wgsl",
    "environment/probe_capture.wgsl",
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
        ShaderVariant::new("lighting/cluster_assign.wgsl", &[]),
        ShaderVariant::new("lighting/cluster_assign.wgsl", &["SPOT_CONES"]),
        ShaderVariant::new("lighting/cluster_assign.wgsl", &["LIST_COUNT"]),
        ShaderVariant::new(
            "lighting/cluster_assign.wgsl",
            &["SPOT_CONES", "LIST_COUNT"],
        ),
        ShaderVariant::new(
            "lighting/cluster_assign.wgsl",
            &["SHADOW_TILES", "LIST_COUNT"],
        ),
        ShaderVariant::new(
            "lighting/cluster_assign.wgsl",
            &["SPOT_CONES", "SHADOW_TILES", "LIST_COUNT"],
        ),
        ShaderVariant::new("lighting/tiled.wgsl", &[]),
        ShaderVariant::new("lighting/tiled.wgsl", &["LIST_COUNT"]),
        ShaderVariant::new("lighting/tiled.wgsl", &["SHADOW_TILES", "LIST_COUNT"]),
        ShaderVariant::new("lighting/list_offsets.wgsl", &[]),
        ShaderVariant::new("lighting/cluster_bounds.wgsl", &[]),
        ShaderVariant::new("tonemap/tonemap.wgsl", &[]),
        ShaderVariant::new("tonemap/tonemap.wgsl", &["HEAT_COUNTS"]),
        super::passes::auto_exposure::VARIANT,
        super::passes::nonfinite_count::VARIANT,
        ShaderVariant::new("lighting/volumes_resolve.wgsl", &[]),
        ShaderVariant::new("debug/debug_view.wgsl", &[]),
        ShaderVariant::new("shadows/depth.wgsl", &[]),
        ShaderVariant::new("shadows/depth.wgsl", &["ALPHA_MASK"]),
        ShaderVariant::new("shadows/stencil.wgsl", &[]),
        super::passes::shadows::RESTORE_VARIANT,
        super::passes::hud::VARIANT,
        super::passes::environment::PREFILTER,
        super::passes::probes::PREFILTER_CUBE,
        super::passes::probes::CAPTURE,
        super::passes::occlusion::CULL,
        super::passes::occlusion::PYRAMID,
    ];
    v.extend(super::passes::gbuffer::variants());
    v.extend(super::passes::antialias::variants());
    v.extend(super::passes::ssao::variants());
    v.push(ShaderVariant::new(
        super::passes::transparent::COMPOSITE_PATH,
        &[],
    ));
    let possible = || {
        let sets = super::passes::lighting_flag_sets(None);
        (0..sets.len()).filter(|&i| super::passes::lighting_flags_possible(i))
    };
    let possible_sets = || possible().map(|i| super::passes::lighting_flag_sets(None)[i]);
    for lighting in possible() {
        for list in 0..super::passes::forward_lists::VARIANTS {
            for mode in crate::frame::Transparency::ALL {
                for maps in [false, true] {
                    v.push(ShaderVariant::new(
                        super::passes::transparent::PATH,
                        super::passes::transparent::flags(lighting, list, mode, maps),
                    ));
                }
            }
        }
    }
    for path in LIGHTING_SHADERS {
        for flags in possible_sets() {
            v.push(ShaderVariant::new(path, flags));
        }
    }
    // The forward shaders' textured and alpha-tested draws, with every lighting flag set.
    for path in ["forward/forward.wgsl", "forward/multipass.wgsl"] {
        for flags in possible_sets() {
            for kind in [&["MAPS"][..], &["MAPS", "ALPHA_MASK"]] {
                v.push(ShaderVariant::new(
                    path,
                    super::passes::with_flags(flags, kind),
                ));
            }
        }
    }
    for path in super::passes::LIGHTMAP_SHADERS {
        for flags in possible_sets() {
            v.push(ShaderVariant::new(
                path,
                super::passes::with_lightmaps(flags),
            ));
        }
    }
    for variant in 0..super::passes::forward_lists::VARIANTS {
        for lighting in possible() {
            v.push(ShaderVariant::new(
                super::passes::forward_lists::PATH,
                super::passes::forward_lists::list_flags(variant, lighting),
            ));
        }
    }
    v
}

/// Why a shader source could not be assembled.
#[derive(Clone, Debug, thiserror::Error, PartialEq)]
pub enum ShaderError {
    #[error("shader file `{0}` is not in the shader library")]
    UnknownFile(String),
    #[error("{file}:{line}: {message}")]
    Preprocess {
        file: String,
        line: usize,
        message: String,
    },
    #[error("shaders/{file}:{line}: {message}")]
    Compile {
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
    assemble_mapped(variant).map(|a| a.text)
}

/// An assembled shader and where each of its lines came from.
#[derive(Debug, Default)]
pub struct Assembly {
    pub text: String,
    /// Per line of `text`: its file and 1-based line there.
    pub origin: Vec<(String, usize)>,
}

/// [`assemble`], keeping each line's origin so that a compiler error in the
/// assembled text can name the file and line it came from.
pub fn assemble_mapped(variant: &ShaderVariant) -> Result<Assembly, ShaderError> {
    let mut out = Assembly::default();
    let mut included = BTreeSet::new();
    let mut declared = BTreeSet::new();
    expand(
        variant.path,
        variant.flags,
        &mut included,
        &mut declared,
        &mut out,
    )?;
    if let Some(flag) = variant.flags.iter().find(|f| !declared.contains(**f)) {
        return Err(ShaderError::Preprocess {
            file: variant.path.into(),
            line: 1,
            message: format!(
                "variant flag `{flag}` is not declared by `#flags` in this shader or its includes"
            ),
        });
    }
    Ok(out)
}

/// `source` (an assembled variant of `variant`) compiled by naga's WGSL front end; an
/// error names the file and line under `shaders/` it came from.
pub fn check_compiles(variant: &ShaderVariant, assembly: &Assembly) -> Result<(), ShaderError> {
    let Err(e) = wgpu::naga::front::wgsl::parse_str(&assembly.text) else {
        return Ok(());
    };
    let (file, line) = e
        .location(&assembly.text)
        .and_then(|l| assembly.origin.get(l.line_number as usize - 1).cloned())
        .unwrap_or_else(|| (variant.path.to_string(), 1));
    Err(ShaderError::Compile {
        file,
        line,
        message: e.message().to_string(),
    })
}

fn expand(
    path: &str,
    flags: &[&str],
    included: &mut BTreeSet<String>,
    declared: &mut BTreeSet<String>,
    out: &mut Assembly,
) -> Result<(), ShaderError> {
    if !included.insert(path.to_string()) {
        return Ok(());
    }
    let src = lookup(path)?;
    expand_source(path, &src, flags, included, declared, out)
}

/// [`expand`] of `src`, the text of `path`.
fn expand_source(
    path: &str,
    src: &str,
    flags: &[&str],
    included: &mut BTreeSet<String>,
    declared: &mut BTreeSet<String>,
    out: &mut Assembly,
) -> Result<(), ShaderError> {
    let own: BTreeSet<&str> = src
        .lines()
        .filter_map(|l| l.trim().strip_prefix("#flags "))
        .flat_map(str::split_whitespace)
        .collect();
    declared.extend(own.iter().map(|f| f.to_string()));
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
        if t.starts_with("#flags ") {
            continue;
        } else if let Some(flag) = t.strip_prefix("#if ") {
            let flag = flag.trim();
            if !own.contains(flag) {
                return Err(err(
                    n,
                    &format!("`#if {flag}`: `{flag}` is not declared by this file's `#flags` line"),
                ));
            }
            let on = flags.contains(&flag);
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
                expand(inc, flags, included, declared, out)?;
            }
        } else if t.starts_with('#') {
            return Err(err(n, "unknown directive"));
        } else if active {
            out.text.push_str(line);
            out.text.push('\n');
            out.origin.push((path.to_string(), n + 1));
        }
    }
    if !stack.is_empty() {
        return Err(err(src.lines().count(), "#if without #endif"));
    }
    Ok(())
}

/// Shader errors found while building modules, by device, until the renderer takes
/// them ([`take_errors`]).
static ERRORS: std::sync::Mutex<Vec<(wgpu::Device, ShaderError)>> =
    std::sync::Mutex::new(Vec::new());

/// The shader errors met building modules on `device` since the last call.
pub fn take_errors(device: &wgpu::Device) -> Vec<ShaderError> {
    let mut all = ERRORS.lock().unwrap_or_else(|e| e.into_inner());
    let (mine, rest): (Vec<_>, Vec<_>) = all.drain(..).partition(|(d, _)| d == device);
    *all = rest;
    mine.into_iter().map(|(_, e)| e).collect()
}

/// Creates a shader module for a variant. The embedded library is validated for
/// every listed variant by the tests; a source read from `LAMPLIGHT_SHADER_DIR` is
/// also checked here, and an error in it (or a preprocessor error) is kept for
/// [`take_errors`], naming file and line, and an empty module stands in (the pipeline
/// built from it fails validation; the renderer reports the shader error).
/// Where the device lacks `SHADER_EARLY_DEPTH_TEST`, `@early_depth_test(force)` is
/// dropped: the image is the same, but shaders with side effects (the light counters)
/// may then also run for fragments that fail the depth test.
pub fn create_module(device: &wgpu::Device, variant: &ShaderVariant) -> wgpu::ShaderModule {
    let checked = assemble_mapped(variant).and_then(|a| {
        if std::env::var_os("LAMPLIGHT_SHADER_DIR").is_some() {
            check_compiles(variant, &a)?;
        }
        Ok(a.text)
    });
    let mut source = match checked {
        Ok(s) => s,
        Err(e) => {
            ERRORS
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .push((device.clone(), e));
            String::new()
        }
    };
    // Alpha-tested variants discard: a depth test forced before the shader would write
    // the depth of the holes too.
    if !device
        .features()
        .contains(wgpu::Features::SHADER_EARLY_DEPTH_TEST)
        || variant.flags.contains(&"ALPHA_MASK")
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
    fn undeclared_and_misspelt_flags_are_errors() {
        let mut included = BTreeSet::new();
        let mut declared = BTreeSet::new();
        let mut out = Assembly::default();
        // A file testing a name it does not declare.
        let src = "#flags A\n#if B\nx\n#endif\n";
        let e = expand_source("t.wgsl", src, &[], &mut included, &mut declared, &mut out);
        assert!(
            matches!(&e, Err(ShaderError::Preprocess { line: 2, message, .. }) if message.contains("`B`")),
            "{e:?}"
        );
        // A variant naming a flag no file declares.
        let e = assemble(&ShaderVariant::new("tonemap/tonemap.wgsl", &["HEAT_COUNT"]));
        assert!(
            matches!(&e, Err(ShaderError::Preprocess { message, .. }) if message.contains("HEAT_COUNT")),
            "{e:?}"
        );
        assemble(&ShaderVariant::new(
            "tonemap/tonemap.wgsl",
            &["HEAT_COUNTS"],
        ))
        .unwrap();
    }

    #[test]
    fn unknown_include_is_an_error() {
        assert_eq!(
            lookup("nope.wgsl").map(|s| s.into_owned()),
            Err(ShaderError::UnknownFile("nope.wgsl".into()))
        );
    }
}
