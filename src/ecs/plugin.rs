//! [`LamplightPlugin`] (resources and system configuration) and [`spawn_scene`].

use super::LamplightSet;
use super::bounds::{update_light_volumes, update_world_bounds};
use super::components::*;
use super::extract::{
    SlotTable, build_frame, build_views, extract_instances, extract_lights, release_previous_frame,
};
use super::light_lists::{LightListState, update_light_lists};
use super::render::{LastFrameStats, ViewImages, render_frame};
use super::visibility::{VisibleEntities, update_visibility};
use crate::frame::{InstanceData, LightData};
use crate::scene::{LightKind, MaterialId, MeshId, Scene, TextureId};
use bevy_ecs::prelude::*;
use std::sync::Arc;

/// Sets up lamplight in a `World` and a `Schedule`.
///
/// [`install`](Self::install) does both halves at once; [`init_resources`](Self::init_resources)
/// inserts the resources (keeping any already present, such as a filled [`AssetStore`]) and
/// [`configure`](Self::configure) chains the [`LamplightSet`]s and adds the systems.
///
/// With a bare `World` and `Schedule`:
///
/// ```
/// use bevy_ecs::prelude::*;
/// use lamplight::ecs::prelude::*;
/// use lamplight::scene::{Assets, MaterialId, MeshData, MeshId};
///
/// let mut world = World::new();
/// let mut schedule = Schedule::default();
/// LamplightPlugin.install(&mut world, &mut schedule);
///
/// let mut assets = Assets::default();
/// let tri = MeshData::new("tri", vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], None, None, vec![0, 1, 2]);
/// let mesh = assets.add_mesh(tri);
/// let material = assets.add_material(Default::default());
/// world.insert_resource(AssetStore(assets.into()));
/// world.insert_resource(RenderSize { width: 800, height: 600 });
///
/// world.spawn((Transform::from_xyz(0.0, 0.0, -5.0), MeshHandle(mesh), MaterialHandle(material)));
/// world.spawn((Transform::from_xyz(0.0, 3.0, 0.0), PointLight { color: glam::Vec3::ONE, intensity: 50.0, range: 10.0, radius: 0.0 }));
/// world.spawn((Transform::IDENTITY, Camera::default()));
///
/// // Once per frame. A bare World must clear its trackers itself (bevy_app's App does it),
/// // or despawn notifications pile up.
/// schedule.run(&mut world);
/// world.clear_trackers();
///
/// let frame = world.resource::<ExtractedFrame>().0.clone().expect("there is a camera");
/// assert_eq!((frame.instances.len(), frame.lights.len(), frame.visible.len()), (1, 1, 1));
/// ```
///
/// The systems rely on running every time the schedule runs (so do not put run conditions
/// on the lamplight sets): despawn notifications are only kept for two runs.
///
/// With `bevy_app` (feature `bevy_app`, on by default) it is a `Plugin`:
/// `App::new().add_plugins(LamplightPlugin)` puts the systems in `PostUpdate`
/// ([`LamplightPlugin::in_schedule`] names another schedule), and the App clears the
/// trackers. `LamplightWindowPlugin` then runs the App in a window or headless; see
/// `docs/plugin.md`.
#[derive(Clone, Copy, Debug, Default)]
pub struct LamplightPlugin;

impl LamplightPlugin {
    /// [`init_resources`](Self::init_resources) then [`configure`](Self::configure).
    pub fn install(&self, world: &mut World, schedule: &mut Schedule) {
        self.init_resources(world);
        self.configure(schedule);
    }

    /// Inserts the lamplight resources that are missing, at their defaults.
    pub fn init_resources(&self, world: &mut World) {
        world.init_resource::<AssetStore>();
        world.init_resource::<RenderSize>();
        world.init_resource::<ExtractedFrame>();
        world.init_resource::<ExtractedViews>();
        world.init_resource::<ViewImages>();
        world.init_resource::<EcsStats>();
        world.init_resource::<VisibleEntities>();
        world.init_resource::<SlotTable<InstanceData>>();
        world.init_resource::<SlotTable<LightData>>();
        world.init_resource::<LightListState>();
        world.init_resource::<LastFrameStats>();
        world.init_resource::<LoadedLightmaps>();
        world.init_resource::<LoadedEnvironment>();
    }

    /// Orders `Bounds → Visibility → Extract → Render`, with `LightLists` inside `Extract`
    /// between the table updates and the frame, and adds the lamplight systems.
    /// The render system draws only when a [`RenderOutput`](super::RenderOutput) resource is present.
    pub fn configure(&self, schedule: &mut Schedule) {
        schedule.configure_sets(
            (
                LamplightSet::Bounds,
                LamplightSet::Visibility,
                LamplightSet::Extract,
                LamplightSet::Render,
            )
                .chain(),
        );
        schedule.configure_sets(
            LamplightSet::LightLists
                .in_set(LamplightSet::Extract)
                .after(extract_instances)
                .after(extract_lights)
                .before(build_frame),
        );
        schedule.add_systems((
            (update_world_bounds, update_light_volumes).in_set(LamplightSet::Bounds),
            update_visibility.in_set(LamplightSet::Visibility),
            (
                release_previous_frame,
                (extract_instances, extract_lights),
                update_light_lists.in_set(LamplightSet::LightLists),
                build_frame,
                build_views,
            )
                .chain()
                .in_set(LamplightSet::Extract),
            render_frame.in_set(LamplightSet::Render),
        ));
    }
}

/// Adds a loaded scene to `world`: appends its assets to the [`AssetStore`] (offsetting
/// mesh, material and texture ids by what the store already holds; an empty store takes
/// them unchanged) and spawns one entity per instance (the static ones
/// [`StaticCaster`]), one per light, and one for the
/// scene's first camera. A scene without cameras spawns the default camera of
/// [`Scene::camera`] when the world has no camera yet, so that it renders like
/// `FrameData::from_scene`. Returns the spawned entities: instances, lights, then camera.
pub fn spawn_scene(world: &mut World, scene: &Scene) -> Vec<Entity> {
    world.init_resource::<AssetStore>();
    let (mesh_base, material_base) = {
        let mut store = world.resource_mut::<AssetStore>();
        let assets = Arc::make_mut(&mut store.0);
        let bases = (
            assets.meshes.len() as u32,
            assets.materials.len() as u32,
            assets.textures.len() as u32,
        );
        assets.meshes.extend(scene.assets.meshes.iter().cloned());
        assets
            .textures
            .extend(scene.assets.textures.iter().cloned());
        assets
            .materials
            .extend(scene.assets.materials.iter().cloned().map(|mut m| {
                for t in [
                    &mut m.base_color_texture,
                    &mut m.metallic_roughness_texture,
                    &mut m.normal_texture,
                    &mut m.occlusion_texture,
                    &mut m.emissive_texture,
                ]
                .into_iter()
                .flatten()
                {
                    t.texture = TextureId(t.texture.0 + bases.2);
                }
                m
            }));
        (bases.0, bases.1)
    };

    let mut spawned = Vec::with_capacity(scene.instances.len() + scene.lights.len() + 1);
    let is_static: std::collections::HashSet<usize> =
        scene.static_instances.iter().copied().collect();
    for (k, instance) in scene.instances.iter().enumerate() {
        let mut entity = world.spawn((
            Transform::from_matrix(instance.world),
            MeshHandle(MeshId(instance.mesh.0 + mesh_base)),
            MaterialHandle(MaterialId(instance.material.0 + material_base)),
        ));
        if is_static.contains(&k) {
            entity.insert(StaticCaster);
        }
        spawned.push(entity.id());
    }
    for (i, light) in scene.lights.iter().enumerate() {
        let transform = Transform::from_matrix(light.world);
        let entity = match light.kind {
            LightKind::Point {
                color,
                intensity,
                range,
                radius,
            } => world.spawn((
                transform,
                PointLight {
                    color,
                    intensity,
                    range,
                    radius,
                },
            )),
            LightKind::Spot {
                color,
                intensity,
                range,
                inner_angle,
                outer_angle,
                radius,
            } => world.spawn((
                transform,
                SpotLight {
                    color,
                    intensity,
                    range,
                    inner_angle,
                    outer_angle,
                    radius,
                },
            )),
            LightKind::Directional { color, illuminance } => {
                world.spawn((transform, DirectionalLight { color, illuminance }))
            }
        };
        let mut entity = entity;
        if let Some(&(_, resolution)) = scene.shadow_lights.iter().find(|(l, _)| *l == i) {
            entity.insert(CastsShadows(crate::frame::ShadowSettings::on(resolution)));
        }
        spawned.push(entity.id());
    }
    for probe in &scene.probes {
        let transform = Transform {
            translation: probe.position,
            ..Transform::IDENTITY
        };
        let probe = super::components::ReflectionProbe(probe.clone());
        spawned.push(world.spawn((transform, probe)).id());
    }
    let has_camera = world.query::<&Camera>().iter(world).next().is_some();
    if !scene.cameras.is_empty() || !has_camera {
        let aspect = world
            .get_resource::<super::components::RenderSize>()
            .map_or(Scene::DEFAULT_ASPECT, |s| {
                s.width.max(1) as f32 / s.height.max(1) as f32
            });
        let camera = scene.camera_for_aspect(aspect);
        spawned.push(
            world
                .spawn((
                    Transform::from_matrix(camera.world),
                    Camera {
                        yfov: camera.yfov,
                        near: camera.znear,
                        // The file's exposure, if it sets one (the CLI and the demo
                        // auto-expose files that set none).
                        settings: crate::frame::ViewSettings {
                            exposure: camera.exposure.unwrap_or_default(),
                            ..Default::default()
                        },
                    },
                ))
                .id(),
        );
    }
    spawned
}
