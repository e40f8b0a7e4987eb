use super::Scene;

/// Parameters of the built-in arena demo scene.
#[derive(Clone, Debug)]
pub struct ArenaLayout {
    pub lights: usize,
    pub seed: u32,
}

pub fn arena_scene(layout: &ArenaLayout) -> Scene {
    let _ = layout;
    Scene::default()
}
