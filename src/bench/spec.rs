//! The bench spec: a TOML file naming scenes, a size, frame counts, the reference renderer's
//! settings and the renderer configurations to measure.
//!
//! ```toml
//! name = "core"              # optional; titles the report and plot (default: the file's stem)
//! size = "640x360"           # WIDTHxHEIGHT of every render and reference
//! warmup = 3                 # frames rendered before timing (default 3)
//! frames = 20                # timed frames, at least 10; the report gives their median
//!
//! [reference]                # handed unchanged to the reference renderer; any keys it reads.
//! samples_per_pixel = 64     # Part of the reference cache key.
//!
//! [[scene]]
//! path = "../scenes/arena_64.gltf"   # relative to this file
//! name = "arena_64"                  # optional; default: the file's stem
//! # reference_image = "arena_64.exr" # optional: use this image (.exr, or .png decoded
//! #                                  # from sRGB) as the ground truth instead of rendering one
//!
//! [[config]]
//! name = "baseline"          # unique; no knobs: the renderer's defaults
//!
//! [[config]]
//! name = "no-ambient"
//! knobs = { ambient = [0.0, 0.0, 0.0] }   # see RenderKnobs; an unknown knob is an error
//! ```
//!
//! Every table refuses unknown keys, so a misspelt key is an error naming it rather than a
//! silently ignored setting.

use super::RenderKnobs;
use super::run::BenchError;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Fewest timed frames a spec may ask for: a median of fewer is too noisy to compare.
pub const MIN_FRAMES: u32 = 10;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpec {
    name: Option<String>,
    size: String,
    #[serde(default = "default_warmup")]
    warmup: u32,
    #[serde(default = "default_frames")]
    frames: u32,
    #[serde(default)]
    reference: toml::Table,
    #[serde(default)]
    scene: Vec<RawScene>,
    #[serde(default)]
    config: Vec<ConfigSpec>,
}

fn default_warmup() -> u32 {
    3
}

fn default_frames() -> u32 {
    20
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScene {
    path: PathBuf,
    name: Option<String>,
    reference_image: Option<PathBuf>,
}

/// A parsed, checked bench spec with paths resolved against the spec's folder.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchSpec {
    pub name: String,
    pub width: u32,
    pub height: u32,
    pub warmup: u32,
    pub frames: u32,
    /// The `[reference]` table, for the reference renderer to interpret.
    pub reference: toml::Table,
    pub scenes: Vec<SceneSpec>,
    pub configs: Vec<ConfigSpec>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct SceneSpec {
    pub name: String,
    pub path: PathBuf,
    /// A ground-truth image to use instead of calling the reference renderer.
    pub reference_image: Option<PathBuf>,
}

/// One renderer configuration: a name and the knobs it sets.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConfigSpec {
    pub name: String,
    #[serde(default)]
    pub knobs: RenderKnobs,
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("size `{s}` is not WIDTHxHEIGHT, e.g. \"640x360\""))?;
    let parse = |v: &str| {
        v.trim()
            .parse::<u32>()
            .map_err(|_| format!("`{v}` in size `{s}` is not a whole number"))
    };
    let (w, h) = (parse(w)?, parse(h)?);
    if w == 0 || h == 0 || w > 16384 || h > 16384 {
        return Err(format!("size {w}x{h} is outside 1x1..16384x16384"));
    }
    Ok((w, h))
}

fn stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string())
}

impl BenchSpec {
    /// Reads and checks a spec file.
    pub fn load(path: &Path) -> Result<BenchSpec, BenchError> {
        let text = std::fs::read_to_string(path).map_err(|e| BenchError::Spec {
            path: path.to_owned(),
            reason: e.to_string(),
        })?;
        let dir = path.parent().unwrap_or(Path::new(""));
        BenchSpec::parse(&text, dir, &stem(path)).map_err(|reason| BenchError::Spec {
            path: path.to_owned(),
            reason,
        })
    }

    /// Parses a spec; relative paths are taken from `base_dir`, and `default_name` names it when
    /// the spec does not.
    pub fn parse(text: &str, base_dir: &Path, default_name: &str) -> Result<BenchSpec, String> {
        let raw: RawSpec = toml::from_str(text).map_err(|e| e.to_string())?;
        let (width, height) = parse_size(&raw.size)?;
        if raw.frames < MIN_FRAMES {
            return Err(format!(
                "frames = {} is too few: time at least {MIN_FRAMES} frames",
                raw.frames
            ));
        }
        if raw.scene.is_empty() {
            return Err("no [[scene]] given".into());
        }
        if raw.config.is_empty() {
            return Err("no [[config]] given".into());
        }
        let scenes: Vec<SceneSpec> = raw
            .scene
            .into_iter()
            .map(|s| SceneSpec {
                name: s.name.unwrap_or_else(|| stem(&s.path)),
                path: base_dir.join(s.path),
                reference_image: s.reference_image.map(|p| base_dir.join(p)),
            })
            .collect();
        unique("scene", scenes.iter().map(|s| s.name.as_str()))?;
        unique("config", raw.config.iter().map(|c| c.name.as_str()))?;
        for c in &raw.config {
            c.knobs
                .validate()
                .map_err(|e| format!("config `{}`: {e}", c.name))?;
        }
        Ok(BenchSpec {
            name: raw.name.unwrap_or_else(|| default_name.to_owned()),
            width,
            height,
            warmup: raw.warmup,
            frames: raw.frames,
            reference: raw.reference,
            scenes,
            configs: raw.config,
        })
    }
}

fn unique<'a>(what: &str, names: impl Iterator<Item = &'a str>) -> Result<(), String> {
    let mut seen = std::collections::BTreeSet::new();
    for n in names {
        if n.trim().is_empty() {
            return Err(format!("a {what} has an empty name"));
        }
        if !seen.insert(n) {
            return Err(format!("two {what}s are named `{n}`"));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const SIZE: &str = "size = \"64x36\"\n";
    const SCENE: &str = "[[scene]]\npath = \"a.gltf\"\n";
    const CONFIG: &str = "[[config]]\nname = \"x\"\n";

    #[test]
    fn a_minimal_spec_parses_with_defaults() {
        let s = BenchSpec::parse(&format!("{SIZE}{SCENE}{CONFIG}"), Path::new("/d"), "n").unwrap();
        assert_eq!((s.name.as_str(), s.width, s.height), ("n", 64, 36));
        assert_eq!((s.warmup, s.frames), (3, 20));
        assert_eq!(s.scenes[0].path, Path::new("/d/a.gltf"));
        assert_eq!(s.scenes[0].name, "a");
        assert_eq!(s.configs[0].knobs, RenderKnobs::default());
    }

    #[test]
    fn bad_specs_say_what_is_wrong() {
        // `top` goes before the tables, `rest` after the scene.
        let err = |top: &str, rest: &str| {
            BenchSpec::parse(&format!("{SIZE}{top}{SCENE}{rest}"), Path::new(""), "n").unwrap_err()
        };
        assert!(err("", "").contains("no [[config]]"));
        assert!(err("frames = 5\n", CONFIG).contains("at least 10"));
        assert!(err("", &format!("{CONFIG}{CONFIG}")).contains("two configs are named `x`"));
        let e = err("", &format!("{CONFIG}knobs = {{ pcf_taps = 4 }}\n"));
        assert!(e.contains("unknown field `pcf_taps`"), "{e}");
        let e = err("", &format!("{CONFIG}knobs = {{ exposure = 0.0 }}\n"));
        assert!(e.contains("config `x`: knob `exposure`"), "{e}");
        let e = err("frame = 12\n", CONFIG);
        assert!(e.contains("unknown field `frame`"), "{e}");
        assert!(err("", "refrence_image = \"r.exr\"\n").contains("refrence_image"));
        let e = BenchSpec::parse(
            &format!("size = \"64\"\n{SCENE}{CONFIG}"),
            Path::new(""),
            "n",
        );
        assert!(e.unwrap_err().contains("WIDTHxHEIGHT"));
    }
}
