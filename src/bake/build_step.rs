//! The bake as a step of a game's build: [`build_step`] from `build.rs` (or an xtask)
//! bakes a glTF scene into a directory when its content hash changed, and tells cargo
//! which files to watch.

use super::{BakeError, BakeReport, BakeSettings, bake_to_dir};
use crate::scene::SceneError;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Why a build step failed; its `Display` names the file and the problem, so a
/// `build.rs` that panics with it gives a readable build error.
#[derive(Debug, thiserror::Error)]
pub enum BuildStepError {
    #[error("lamplight bake of {}: cannot load the scene: {source}", path.display())]
    Scene {
        path: PathBuf,
        #[source]
        source: SceneError,
    },
    #[error("lamplight bake into {}: cannot lock {}: {source}", dir.display(), lock.display())]
    Lock {
        dir: PathBuf,
        lock: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("lamplight bake of {}: {source}", scene.display())]
    Bake {
        scene: PathBuf,
        #[source]
        source: BakeError,
    },
}

/// What a build step did.
#[derive(Clone, Debug, PartialEq)]
pub struct BuildStepReport {
    /// Whether it baked; `false`: the directory already held this bake.
    pub baked: bool,
    /// The manifest of the bake in the output directory.
    pub manifest: PathBuf,
    /// The scene file, its buffers and its images: the files the bake depends on.
    pub inputs: Vec<PathBuf>,
    /// Wall time of the step (loading, hashing, and the bake when there was one).
    pub seconds: f64,
    /// The baker's warnings, if it baked.
    pub warnings: Vec<String>,
}

/// For a game's `build.rs`: [`bake_if_changed`], then one
/// `cargo:rerun-if-changed=PATH` line per input (the scene, its buffers, its images),
/// so cargo runs the build script again only when one of them changes. An unchanged
/// bake (same content hash, undamaged atlases) is left alone.
///
/// ```no_run
/// // build.rs
/// fn main() {
///     let out = std::path::Path::new(&std::env::var("OUT_DIR").unwrap()).join("bake");
///     let settings = lamplight::bake::BakeSettings::default();
///     if let Err(e) = lamplight::bake::build_step("assets/level.gltf", &out, &settings) {
///         panic!("{e}");
///     }
/// }
/// ```
pub fn build_step(
    scene: impl AsRef<Path>,
    out_dir: impl AsRef<Path>,
    settings: &BakeSettings,
) -> Result<BuildStepReport, BuildStepError> {
    let report = bake_if_changed(scene.as_ref(), out_dir.as_ref(), settings)?;
    for input in &report.inputs {
        println!("cargo:rerun-if-changed={}", input.display());
    }
    Ok(report)
}

/// Bakes `scene` into `out_dir` unless it already holds the bake of the same inputs
/// (see [`bake_to_dir`]); prints nothing.
pub fn bake_if_changed(
    scene: &Path,
    out_dir: &Path,
    settings: &BakeSettings,
) -> Result<BuildStepReport, BuildStepError> {
    let started = Instant::now();
    let loaded = crate::scene::load_gltf(scene).map_err(|source| BuildStepError::Scene {
        path: scene.to_path_buf(),
        source,
    })?;
    let inputs = scene_inputs(scene);
    // Build steps running at once (a game's build and its tests, parallel build scripts)
    // take turns on one directory: the later one then finds the bake up to date instead
    // of rewriting files under the earlier one's reader.
    let _lock = lock_dir(out_dir)?;
    let (report, warnings) =
        bake_to_dir(&loaded, settings, out_dir, None, false).map_err(|source| {
            BuildStepError::Bake {
                scene: scene.to_path_buf(),
                source,
            }
        })?;
    let (baked, manifest) = match report {
        BakeReport::UpToDate { manifest } => (false, manifest),
        BakeReport::Written { manifest, .. } => (true, manifest),
        BakeReport::Share { path, .. } => (true, path),
    };
    Ok(BuildStepReport {
        baked,
        manifest,
        inputs,
        seconds: started.elapsed().as_secs_f64(),
        warnings,
    })
}

/// An exclusive lock on `dir`, held until the returned file is dropped. The lock file sits
/// beside the directory (`.NAME.lock`), so the directory holds only the bake.
fn lock_dir(dir: &Path) -> Result<std::fs::File, BuildStepError> {
    let name = dir.file_name().unwrap_or(dir.as_os_str()).to_string_lossy();
    let parent = dir
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let lock = parent.join(format!(".{name}.lock"));
    let fail = |source| BuildStepError::Lock {
        dir: dir.to_path_buf(),
        lock: lock.clone(),
        source,
    };
    std::fs::create_dir_all(parent).map_err(fail)?;
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&lock)
        .map_err(fail)?;
    file.lock().map_err(fail)?;
    Ok(file)
}

/// The scene file and the external files its buffers and images name (data URIs and
/// the GLB chunk are inside the file). The scene loaded, so the file parses.
pub fn scene_inputs(scene: &Path) -> Vec<PathBuf> {
    let mut inputs = vec![scene.to_path_buf()];
    let Ok(doc) = gltf::Gltf::open(scene) else {
        return inputs;
    };
    let base = scene.parent().unwrap_or(Path::new(""));
    let buffers = doc.buffers().filter_map(|b| match b.source() {
        gltf::buffer::Source::Uri(uri) => Some(uri.to_string()),
        gltf::buffer::Source::Bin => None,
    });
    let images = doc.images().filter_map(|i| match i.source() {
        gltf::image::Source::Uri { uri, .. } => Some(uri.to_string()),
        gltf::image::Source::View { .. } => None,
    });
    for uri in buffers.chain(images) {
        if uri.starts_with("data:") {
            continue;
        }
        let path = base.join(percent_decode(&uri));
        if !inputs.contains(&path) {
            inputs.push(path);
        }
    }
    inputs
}

/// `%XX` escapes of a relative URI, as glTF allows them.
fn percent_decode(uri: &str) -> String {
    let bytes = uri.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        let hex = |b: u8| (b as char).to_digit(16);
        if bytes[i] == b'%'
            && i + 2 < bytes.len()
            && let (Some(h), Some(l)) = (hex(bytes[i + 1]), hex(bytes[i + 2]))
        {
            out.push((h * 16 + l) as u8);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

#[cfg(test)]
mod tests {
    use super::percent_decode;

    #[test]
    fn decodes_escapes_and_keeps_the_rest() {
        assert_eq!(percent_decode("my%20mesh.bin"), "my mesh.bin");
        assert_eq!(percent_decode("a%2"), "a%2");
        assert_eq!(percent_decode("plain.png"), "plain.png");
    }
}
