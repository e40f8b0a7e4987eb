use super::Scene;
use std::path::Path;

/// Why a glTF file could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{0}")]
    Todo(String),
}

pub fn load_gltf(path: &Path) -> Result<Scene, SceneError> {
    let _ = path;
    Err(SceneError::Todo("not yet".into()))
}

pub fn load_gltf_slice(bytes: &[u8], base_dir: Option<&Path>) -> Result<Scene, SceneError> {
    let _ = (bytes, base_dir);
    Err(SceneError::Todo("not yet".into()))
}
