//! [`SceneApp`]: a `World` and `Schedule` with lamplight installed and a scene spawned.
//! The CLI and the demo drive lamplight through it, exactly as a game would.

use super::components::{
    BakedLight, Camera, CastsShadows, DirectionalLight, ExtractedFrame, Lightmapped,
    LoadedEnvironment, LoadedLightmaps, MeshHandle, PointLight, RenderSize, SpotLight,
    StaticCaster, Transform,
};
use super::plugin::{LamplightPlugin, spawn_scene};
use super::render::{LastFrameStats, RenderOutput};
use super::{EcsStats, LamplightSet};
use crate::bake::SceneLightmaps;
use crate::frame::{DebugView, FrameData, ViewSettings};
use crate::scene::{Scene, arena_light_position};
use bevy_ecs::prelude::*;
use glam::Vec3;

/// Moves its light on the demo's deterministic orbit around `base`.
#[derive(Component, Clone, Copy, Debug)]
pub struct MovingLight {
    pub base: Vec3,
    pub index: usize,
}

/// Moves its instance on a small deterministic circle (radius [`MovingInstance::RADIUS`],
/// horizontal) around `base`.
#[derive(Component, Clone, Copy, Debug)]
pub struct MovingInstance {
    pub base: Vec3,
    pub index: usize,
}

impl MovingInstance {
    pub const RADIUS: f32 = 0.75;

    /// Where it is at `seconds`.
    pub fn position(&self, seconds: f32) -> Vec3 {
        let a = seconds * 1.3 + self.index as f32 * 2.39996;
        self.base + Vec3::new(a.cos(), 0.0, a.sin()) * Self::RADIUS
    }
}

/// Sways its camera from `base`: up to [`MovingCamera::SWAY`] metres sideways and
/// [`MovingCamera::TURN`] radians of yaw, on a period of about nine seconds, so every
/// frame sees the scene from a new place (what culling a moving view costs).
#[derive(Component, Clone, Copy, Debug)]
pub struct MovingCamera {
    pub base: Transform,
}

impl MovingCamera {
    pub const SWAY: f32 = 1.0;
    pub const TURN: f32 = 0.1;

    /// Its transform at `seconds`.
    pub fn transform(&self, seconds: f32) -> Transform {
        let s = (seconds * 0.7).sin();
        let b = self.base;
        Transform {
            translation: b.translation + b.rotation * Vec3::X * (Self::SWAY * s),
            rotation: b.rotation * glam::Quat::from_rotation_y(Self::TURN * s),
            ..b
        }
    }
}

fn animate_camera(time: Res<AnimationTime>, mut cameras: Query<(&MovingCamera, &mut Transform)>) {
    if !time.is_changed() {
        return;
    }
    for (m, mut t) in &mut cameras {
        *t = m.transform(time.0);
    }
}

/// Seconds since the app started, as the light animation sees it.
#[derive(Resource, Clone, Copy, Debug, Default)]
struct AnimationTime(f32);

fn animate_lights(time: Res<AnimationTime>, mut lights: Query<(&MovingLight, &mut Transform)>) {
    if !time.is_changed() {
        return;
    }
    for (m, mut t) in &mut lights {
        t.translation = arena_light_position(m.base, m.index, time.0);
    }
}

fn animate_instances(
    time: Res<AnimationTime>,
    mut instances: Query<(&MovingInstance, &mut Transform)>,
) {
    if !time.is_changed() {
        return;
    }
    for (m, mut t) in &mut instances {
        t.translation = m.position(time.0);
    }
}

/// Lights a spawned scene with a bake of it: `instances` and `lights` are the entities
/// [`spawn_scene`] returned for the scene's instances and lights, in scene order. Marks
/// the lightmapped instances [`Lightmapped`] and the baked lights [`BakedLight`] and
/// makes the lightmaps the [`LoadedLightmaps`]; `None` removes all three again.
pub fn apply_lightmaps(
    world: &mut World,
    instances: &[Entity],
    lights: &[Entity],
    lightmaps: Option<&SceneLightmaps>,
) {
    for (i, &e) in instances.iter().enumerate() {
        match lightmaps.and_then(|l| l.entry_of_instance.get(i).copied().flatten()) {
            Some(k) => {
                world.entity_mut(e).insert(Lightmapped(k));
            }
            None => {
                world.entity_mut(e).remove::<Lightmapped>();
            }
        }
    }
    for (i, &e) in lights.iter().enumerate() {
        if lightmaps.is_some_and(|l| l.baked_lights.contains(&i)) {
            world.entity_mut(e).insert(BakedLight);
        } else {
            world.entity_mut(e).remove::<BakedLight>();
        }
    }
    world.insert_resource(LoadedLightmaps(lightmaps.map(|l| l.lightmaps.clone())));
}

/// A minimal game: one world, one schedule, one scene.
pub struct SceneApp {
    pub world: World,
    pub schedule: Schedule,
    camera: Entity,
    /// The scene's instances and lights, in scene order.
    instances: Vec<Entity>,
    lights: Vec<Entity>,
}

impl SceneApp {
    /// Installs [`LamplightPlugin`] and spawns `scene` viewed at `width`×`height`.
    pub fn new(scene: &Scene, width: u32, height: u32) -> SceneApp {
        let mut world = World::new();
        let mut schedule = Schedule::default();
        LamplightPlugin.install(&mut world, &mut schedule);
        world.insert_resource(RenderSize { width, height });
        world.init_resource::<AnimationTime>();
        schedule.add_systems(
            (animate_lights, animate_instances, animate_camera).before(LamplightSet::Bounds),
        );
        let spawned = spawn_scene(&mut world, scene);
        let instances = spawned[..scene.instances.len()].to_vec();
        let lights =
            spawned[scene.instances.len()..scene.instances.len() + scene.lights.len()].to_vec();
        let camera = world
            .query_filtered::<Entity, With<Camera>>()
            .iter(&world)
            .min()
            .expect("spawn_scene always provides a camera");
        SceneApp {
            world,
            schedule,
            camera,
            instances,
            lights,
        }
    }

    /// Lights the scene with a bake of it (see `bake::load_frame_lightmaps`): marks its
    /// lightmapped instances [`Lightmapped`] and its baked lights [`BakedLight`], and
    /// makes the lightmaps the [`LoadedLightmaps`]. `None` removes them again.
    pub fn set_lightmaps(&mut self, lightmaps: Option<&SceneLightmaps>) {
        apply_lightmaps(&mut self.world, &self.instances, &self.lights, lightmaps);
    }

    /// Lights the scene with `environment` (the [`LoadedEnvironment`] resource): its
    /// sky and image-based light; `None`: the uniform ambient again.
    pub fn set_environment(
        &mut self,
        environment: Option<std::sync::Arc<crate::environment::Environment>>,
    ) {
        self.world.insert_resource(LoadedEnvironment(environment));
    }

    /// Makes every point light move on its own orbit as time advances, except the
    /// [`BakedLight`]s (set them first with [`SceneApp::set_lightmaps`]): the lightmaps
    /// hold their light where the bake saw them.
    pub fn animate_point_lights(&mut self) {
        let lights: Vec<(Entity, Vec3)> = self
            .world
            .query_filtered::<(Entity, &Transform), (With<PointLight>, Without<BakedLight>)>()
            .iter(&self.world)
            .map(|(e, t)| (e, t.translation))
            .collect();
        for (index, (e, base)) in lights.into_iter().enumerate() {
            self.world.entity_mut(e).insert(MovingLight { base, index });
        }
    }

    /// Makes the active camera sway as time advances ([`MovingCamera`]).
    pub fn animate_camera(&mut self) {
        let base = self
            .world
            .get::<Transform>(self.camera)
            .copied()
            .unwrap_or_default();
        self.world
            .entity_mut(self.camera)
            .insert(MovingCamera { base });
    }

    /// Makes every instance that is not a [`StaticCaster`] move on its own small circle
    /// ([`MovingInstance`]) as time advances: the dynamic shadow casters.
    pub fn animate_dynamic_instances(&mut self) {
        let moving: Vec<(Entity, Vec3)> = self
            .world
            .query_filtered::<(Entity, &Transform), (With<MeshHandle>, Without<StaticCaster>)>()
            .iter(&self.world)
            .map(|(e, t)| (e, t.translation))
            .collect();
        for (index, (e, base)) in moving.into_iter().enumerate() {
            self.world
                .entity_mut(e)
                .insert(MovingInstance { base, index });
        }
    }

    /// Gives every light [`CastsShadows`] with `settings`, or takes it away (`None`).
    pub fn set_shadows(&mut self, settings: Option<crate::frame::ShadowSettings>) {
        let lights: Vec<Entity> = self
            .world
            .query_filtered::<Entity, Or<(With<PointLight>, With<SpotLight>, With<DirectionalLight>)>>()
            .iter(&self.world)
            .collect();
        for e in lights {
            match settings {
                Some(s) => {
                    self.world.entity_mut(e).insert(CastsShadows(s));
                }
                None => {
                    self.world.entity_mut(e).remove::<CastsShadows>();
                }
            }
        }
    }

    pub fn set_time(&mut self, seconds: f32) {
        self.world.resource_mut::<AnimationTime>().0 = seconds;
    }

    pub fn set_output(&mut self, output: RenderOutput) {
        self.world.insert_resource(output);
    }

    pub fn output_mut(&mut self) -> Option<Mut<'_, RenderOutput>> {
        self.world.get_resource_mut::<RenderOutput>()
    }

    /// Follows a window resize (0×0 while minimised pauses rendering).
    pub fn resize(&mut self, width: u32, height: u32) {
        self.world.insert_resource(RenderSize { width, height });
        if let Some(mut out) = self.output_mut() {
            if let RenderOutput::Window(s) = out.as_mut() {
                s.resize(width, height);
            }
        }
    }

    /// Runs one frame: animation, bounds, visibility, extraction, rendering.
    pub fn update(&mut self) {
        self.schedule.run(&mut self.world);
        self.world.clear_trackers();
    }

    /// Compiles the pipelines the next frame needs without showing it: the systems
    /// run with the output set aside, then its renderer draws the extracted frame
    /// once into a scratch target ([`crate::render::Renderer::warm_up`]). `None`
    /// without an output or a camera.
    pub fn warm_up(
        &mut self,
    ) -> Option<Result<crate::render::FrameStats, crate::render::RenderError>> {
        let mut output = self.world.remove_resource::<RenderOutput>()?;
        self.update();
        let result = self.frame().cloned().map(|frame| match &mut output {
            RenderOutput::Headless(r) => r.renderer.warm_up(&frame),
            RenderOutput::Window(s) => s.renderer.warm_up(&frame),
        });
        self.world.insert_resource(output);
        result
    }

    pub fn camera_transform(&self) -> Transform {
        *self
            .world
            .get::<Transform>(self.camera)
            .expect("camera entity")
    }

    pub fn set_camera_transform(&mut self, t: Transform) {
        self.world.entity_mut(self.camera).insert(t);
    }

    /// The camera's view settings (debug view, lighting method, exposure, ...).
    pub fn view_settings(&self) -> ViewSettings {
        self.world
            .get::<Camera>(self.camera)
            .expect("camera entity")
            .settings
    }

    pub fn set_view_settings(&mut self, settings: ViewSettings) {
        if let Some(mut c) = self.world.get_mut::<Camera>(self.camera) {
            c.settings = settings;
        }
    }

    pub fn debug_view(&self) -> DebugView {
        self.world
            .get::<Camera>(self.camera)
            .expect("camera entity")
            .settings
            .debug_view
    }

    pub fn set_debug_view(&mut self, view: DebugView) {
        if let Some(mut c) = self.world.get_mut::<Camera>(self.camera) {
            c.settings.debug_view = view;
        }
    }

    pub fn frame(&self) -> Option<&FrameData> {
        self.world.resource::<ExtractedFrame>().0.as_ref()
    }

    pub fn last_frame(&self) -> &LastFrameStats {
        self.world.resource::<LastFrameStats>()
    }

    pub fn ecs_stats(&self) -> &EcsStats {
        self.world.resource::<EcsStats>()
    }
}
