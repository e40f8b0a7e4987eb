//! The ECS integration against `FrameData::from_scene`, and its change detection.

use bevy_ecs::prelude::*;
use glam::{Mat4, Quat, Vec3};
use lamplight::ecs::prelude::*;
use lamplight::ecs::{LightListState, SlotTable, light_volume};
use lamplight::frame::{DebugView, FrameData, InstanceData, LightData, ViewSettings};
use lamplight::lights::LightListBuilder;
use lamplight::math::{Aabb, spot_cone_bounding_sphere};
use lamplight::scene::{
    Assets, LightKind, Material, MaterialId, MeshData, MeshId, Scene, SceneCamera, SceneInstance,
    SceneLight, TextureData, TextureId, TextureRef,
};
use std::sync::Arc;

const W: u32 = 640;
const H: u32 = 360;
const SETTINGS: ViewSettings = ViewSettings {
    debug_view: DebugView::Normal,
    exposure: lamplight::frame::Exposure::Manual(1.5),
    tonemap: lamplight::frame::Tonemap::Aces,
    ambient: Vec3::new(0.01, 0.02, 0.03),
    lighting: lamplight::frame::LightingMethod::DeferredTiled,
    count_light_evaluations: true,
    exact_surface: false,
    shadows: lamplight::frame::ShadowConfig::DEFAULT,
    anti_aliasing: lamplight::frame::AntiAliasing::Off,
    aa_edges: lamplight::frame::AaEdges::Luma,
    transparency: lamplight::frame::Transparency::Oit,
    count_nonfinite: false,
    ambient_occlusion: lamplight::frame::AmbientOcclusion::DEFAULT,
    geometry: lamplight::frame::GeometrySettings::FULL,
};

fn box_mesh(name: &str, half: Vec3) -> MeshData {
    let positions = (0..8)
        .map(|i| {
            let s = |bit: u32| if i & bit == 0 { -1.0 } else { 1.0 };
            (half * Vec3::new(s(1), s(2), s(4))).to_array()
        })
        .collect();
    #[rustfmt::skip]
    let indices = vec![
        0, 2, 1, 1, 2, 3, // -z
        4, 5, 6, 5, 7, 6, // +z
        0, 1, 4, 1, 5, 4, // -y
        2, 6, 3, 3, 6, 7, // +y
        0, 4, 2, 2, 4, 6, // -x
        1, 3, 5, 3, 7, 5, // +x
    ];
    MeshData::new(name, positions, None, None, indices)
}

/// A small arena: a floor, a grid of pillars and crates (some behind the camera, some
/// beside it), point, spot and directional lights, and a camera looking at the origin.
fn arena() -> Scene {
    let mut assets = Assets::default();
    let floor = assets.add_mesh(box_mesh("floor", Vec3::new(10.0, 0.1, 10.0)));
    let pillar = assets.add_mesh(box_mesh("pillar", Vec3::new(0.3, 1.5, 0.3)));
    let crate_ = assets.add_mesh(box_mesh("crate", Vec3::splat(0.5)));
    let texture = assets.add_texture(TextureData {
        name: "checker".into(),
        width: 2,
        height: 2,
        rgba8: vec![255; 16],
    });
    let stone = assets.add_material(Material {
        name: "stone".into(),
        ..Material::default()
    });
    let wood = assets.add_material(Material {
        name: "wood".into(),
        base_color_texture: Some(TextureRef::new(texture)),
        ..Material::default()
    });
    let metal = assets.add_material(Material {
        name: "metal".into(),
        metallic: 1.0,
        ..Material::default()
    });

    let mut instances = vec![SceneInstance {
        name: "floor".into(),
        mesh: floor,
        material: stone,
        world: Mat4::from_translation(Vec3::new(0.0, -0.1, 0.0)),
    }];
    for x in -2..=2 {
        for z in -2..=2 {
            let (mesh, material) = if (x + z) % 2 == 0 {
                (pillar, metal)
            } else {
                (crate_, wood)
            };
            let world = Mat4::from_scale_rotation_translation(
                Vec3::new(1.0, 1.0 + 0.1 * (x + 2) as f32, 1.0),
                Quat::from_rotation_y(0.3 * (x * 5 + z) as f32),
                Vec3::new(3.0 * x as f32, 1.0, 3.0 * z as f32),
            );
            instances.push(SceneInstance {
                name: format!("obj{x}{z}"),
                mesh,
                material,
                world,
            });
        }
    }
    // Culled: behind the camera, far to the side, below the floor far away.
    for (i, p) in [
        Vec3::new(0.0, 4.0, 40.0),
        Vec3::new(-80.0, 1.0, 0.0),
        Vec3::new(5.0, -60.0, 5.0),
    ]
    .into_iter()
    .enumerate()
    {
        instances.push(SceneInstance {
            name: format!("hidden{i}"),
            mesh: crate_,
            material: wood,
            world: Mat4::from_translation(p),
        });
    }

    let point = |p: Vec3, c: Vec3| SceneLight {
        name: "point".into(),
        kind: LightKind::Point {
            color: c,
            intensity: 40.0,
            range: 8.0,
            radius: 0.1,
        },
        world: Mat4::from_translation(p),
    };
    let lights = vec![
        point(Vec3::new(-4.0, 3.0, -4.0), Vec3::new(1.0, 0.5, 0.2)),
        point(Vec3::new(4.0, 3.0, -4.0), Vec3::new(0.2, 0.5, 1.0)),
        SceneLight {
            name: "spot".into(),
            kind: LightKind::Spot {
                color: Vec3::ONE,
                intensity: 200.0,
                range: 15.0,
                inner_angle: 0.2,
                outer_angle: 0.4,
                radius: 0.0,
            },
            world: Mat4::look_at_rh(Vec3::new(0.0, 8.0, 0.0), Vec3::ZERO, Vec3::Z).inverse(),
        },
        point(Vec3::new(0.0, 2.0, 5.0), Vec3::ONE),
        SceneLight {
            name: "wide spot".into(),
            kind: LightKind::Spot {
                color: Vec3::new(1.0, 0.9, 0.8),
                intensity: 100.0,
                range: 6.0,
                inner_angle: 0.9,
                outer_angle: 1.2,
                radius: 0.3,
            },
            world: Mat4::look_at_rh(Vec3::new(6.0, 4.0, 6.0), Vec3::ZERO, Vec3::Y).inverse(),
        },
        SceneLight {
            name: "sun".into(),
            kind: LightKind::Directional {
                color: Vec3::new(1.0, 0.95, 0.9),
                illuminance: 3.0,
            },
            world: Mat4::from_quat(Quat::from_euler(glam::EulerRot::XYZ, -0.9, 0.4, 0.0)),
        },
    ];
    let camera = SceneCamera {
        name: "main".into(),
        world: Mat4::look_at_rh(Vec3::new(0.0, 6.0, 14.0), Vec3::ZERO, Vec3::Y).inverse(),
        yfov: 50f32.to_radians(),
        znear: 0.1,
        aspect: None,
        exposure: None,
    };
    Scene {
        assets,
        nodes: Vec::new(),
        instances,
        lights,
        cameras: vec![camera],
        warnings: Vec::new(),
        ..Default::default()
    }
}

struct Fixture {
    world: World,
    schedule: Schedule,
    scene: Scene,
    /// The entity of `scene.instances[i]`.
    instances: Vec<Entity>,
    /// The entity of `scene.lights[i]`.
    lights: Vec<Entity>,
    camera: Entity,
}

impl Fixture {
    fn new() -> Fixture {
        let scene = arena();
        let mut world = World::new();
        let mut schedule = Schedule::default();
        LamplightPlugin.install(&mut world, &mut schedule);
        world.insert_resource(RenderSize {
            width: W,
            height: H,
        });
        let spawned = spawn_scene(&mut world, &scene);
        let (n, l) = (scene.instances.len(), scene.lights.len());
        assert_eq!(spawned.len(), n + l + 1);
        let camera = spawned[n + l];
        world.get_mut::<Camera>(camera).unwrap().settings = SETTINGS;
        Fixture {
            world,
            schedule,
            instances: spawned[..n].to_vec(),
            lights: spawned[n..n + l].to_vec(),
            camera,
            scene,
        }
    }

    fn run(&mut self) -> FrameData {
        self.schedule.run(&mut self.world);
        self.world.clear_trackers();
        self.frame()
    }

    fn frame(&self) -> FrameData {
        let frame = self.world.resource::<ExtractedFrame>().0.clone();
        frame.expect("a frame is extracted when there is a camera")
    }

    fn stats(&self) -> EcsStats {
        *self.world.resource::<EcsStats>()
    }

    fn instance_slot(&self, e: Entity) -> usize {
        let table = self.world.resource::<SlotTable<InstanceData>>();
        table.slot(e).expect("instance entity has a slot") as usize
    }

    fn light_slot(&self, e: Entity) -> usize {
        let table = self.world.resource::<SlotTable<LightData>>();
        table.slot(e).expect("light entity has a slot") as usize
    }

    fn set_transform(&mut self, e: Entity, t: Transform) {
        *self.world.get_mut::<Transform>(e).unwrap() = t;
    }

    /// Asserts that `frame` shows what `FrameData::from_scene` shows for the fixture's
    /// scene with the given instances and lights removed, matching entities to scene
    /// items through the slot tables.
    fn assert_matches_scene(
        &self,
        frame: &FrameData,
        skip_instances: &[usize],
        skip_lights: &[usize],
    ) {
        let mut scene = self.scene.clone();
        let kept_instances: Vec<usize> = (0..scene.instances.len())
            .filter(|i| !skip_instances.contains(i))
            .collect();
        let kept_lights: Vec<usize> = (0..scene.lights.len())
            .filter(|i| !skip_lights.contains(i))
            .collect();
        scene.instances = kept_instances
            .iter()
            .map(|&i| self.scene.instances[i].clone())
            .collect();
        scene.lights = kept_lights
            .iter()
            .map(|&i| self.scene.lights[i].clone())
            .collect();
        let expected = FrameData::from_scene(&scene, W, H, SETTINGS);

        assert_view_close(&frame.view, &expected.view);
        assert_eq!(frame.assets.meshes.len(), expected.assets.meshes.len());
        assert_eq!(frame.assets.materials, expected.assets.materials);

        assert_eq!(frame.instances.len(), expected.instances.len());
        let mut slot_of_expected = Vec::new();
        for (k, &i) in kept_instances.iter().enumerate() {
            let slot = self.instance_slot(self.instances[i]);
            assert_instance_close(
                &frame.instances[slot],
                &expected.instances[k],
                &format!("instance {i}"),
            );
            slot_of_expected.push(slot as u32);
        }
        let mut expected_visible: Vec<u32> = expected
            .visible
            .iter()
            .map(|&k| slot_of_expected[k as usize])
            .collect();
        expected_visible.sort_unstable();
        let mut visible = frame.visible.to_vec();
        visible.sort_unstable();
        assert_eq!(visible, expected_visible, "visible sets differ");

        assert_eq!(frame.lights.len(), expected.lights.len());
        for (k, &i) in kept_lights.iter().enumerate() {
            let slot = self.light_slot(self.lights[i]);
            assert_light_close(
                &frame.lights[slot],
                &expected.lights[k],
                &format!("light {i}"),
            );
        }
        self.assert_tables_consistent();
    }

    /// The frame's light lists equal a rebuild from the frame's own tables, and the
    /// builder's state agrees with them.
    fn assert_light_lists_match_tables(&self, frame: &FrameData) {
        let bounds: Vec<Aabb> = frame.instances.iter().map(|i| i.bounds).collect();
        let expected = LightListBuilder::new()
            .rebuild(&bounds, &frame.lights)
            .clone();
        if let Some(m) = frame.object_lights.first_mismatch(&expected) {
            panic!("light lists differ from a rebuild: {m}");
        }
        let state = self.world.resource::<LightListState>();
        assert!(Arc::ptr_eq(&state.builder().shared(), &frame.object_lights));
    }

    /// Scene light indices of the lights in instance entity `e`'s list.
    fn scene_lights_of(&self, frame: &FrameData, e: Entity) -> Vec<u32> {
        let mut scene_of_slot = vec![u32::MAX; frame.lights.len()];
        for (k, &light) in self.lights.iter().enumerate() {
            if let Some(slot) = self.world.resource::<SlotTable<LightData>>().slot(light) {
                scene_of_slot[slot as usize] = k as u32;
            }
        }
        let mut lights: Vec<u32> = frame
            .object_lights
            .for_object(self.instance_slot(e))
            .iter()
            .map(|&slot| scene_of_slot[slot as usize])
            .collect();
        lights.sort_unstable();
        lights
    }

    /// Slot tables: every slot's owner maps back to that slot.
    fn assert_tables_consistent(&self) {
        let instances = self.world.resource::<SlotTable<InstanceData>>();
        for (i, &e) in instances.entities().iter().enumerate() {
            assert_eq!(instances.slot(e), Some(i as u32));
        }
        assert_eq!(instances.entities().len(), instances.values().len());
        let lights = self.world.resource::<SlotTable<LightData>>();
        for (i, &e) in lights.entities().iter().enumerate() {
            assert_eq!(lights.slot(e), Some(i as u32));
        }
        assert_eq!(lights.entities().len(), lights.values().len());
    }
}

fn close_mat(a: &Mat4, b: &Mat4) -> bool {
    a.abs_diff_eq(*b, 1e-4)
}

fn close_vec(a: Vec3, b: Vec3) -> bool {
    a.abs_diff_eq(b, 1e-4)
}

fn assert_view_close(a: &lamplight::frame::ViewData, b: &lamplight::frame::ViewData) {
    assert!(close_mat(&a.world_from_view, &b.world_from_view));
    assert!(close_mat(&a.view_from_world, &b.view_from_world));
    assert!(close_mat(&a.clip_from_view, &b.clip_from_view));
    assert_eq!(
        (a.width, a.height, a.near, a.yfov),
        (b.width, b.height, b.near, b.yfov)
    );
    assert_eq!(a.settings, b.settings);
}

fn assert_instance_close(a: &InstanceData, b: &InstanceData, what: &str) {
    assert_eq!((a.mesh, a.material), (b.mesh, b.material), "{what}");
    assert!(
        close_mat(&a.world, &b.world),
        "{what}: {:?} vs {:?}",
        a.world,
        b.world
    );
    assert!(
        close_vec(a.bounds.min, b.bounds.min) && close_vec(a.bounds.max, b.bounds.max),
        "{what}: {:?} vs {:?}",
        a.bounds,
        b.bounds
    );
}

fn assert_light_close(a: &LightData, b: &LightData, what: &str) {
    assert_eq!(a.ty, b.ty, "{what}");
    assert!(close_vec(a.position, b.position), "{what}");
    assert!(close_vec(a.direction, b.direction), "{what}");
    assert!(close_vec(a.radiance, b.radiance), "{what}");
    assert_eq!(
        (a.range, a.cos_inner, a.cos_outer),
        (b.range, b.cos_inner, b.cos_outer),
        "{what}"
    );
}

#[test]
fn first_frame_matches_from_scene() {
    let mut f = Fixture::new();
    let frame = f.run();
    let expected = FrameData::from_scene(&f.scene, W, H, SETTINGS);
    assert!(
        !expected.visible.is_empty() && expected.visible.len() < expected.instances.len(),
        "the scene must have both visible and culled instances"
    );
    f.assert_matches_scene(&frame, &[], &[]);
    assert!(frame.instances_generation > 0 && frame.lights_generation > 0);
    let stats = f.stats();
    let spots_and_points = 5;
    assert_eq!(
        stats,
        EcsStats {
            bounds_updated: f.scene.instances.len(),
            light_volumes_updated: spots_and_points,
            instances_updated: f.scene.instances.len(),
            lights_updated: f.scene.lights.len(),
            visible: expected.visible.len(),
            visibility_recomputed: true,
            light_lists_updated: f.scene.instances.len(),
            light_lists_rebuilt: true,
        }
    );
    // Every mesh entity got bounds and every point or spot light a volume.
    for (i, &e) in f.instances.iter().enumerate() {
        assert_eq!(
            f.world.get::<WorldBounds>(e).unwrap().0,
            frame.instances[f.instance_slot(e)].bounds,
            "instance {i}"
        );
    }
    for &e in &f.lights {
        let data = frame.lights[f.light_slot(e)];
        assert_eq!(f.world.get::<LightVolume>(e).copied(), light_volume(&data));
    }
}

#[test]
fn unchanged_world_costs_nothing() {
    let mut f = Fixture::new();
    let first = f.run();
    let visible_before = f.world.resource::<VisibleEntities>().entities.clone();
    for _ in 0..3 {
        let frame = f.run();
        assert_eq!(
            f.stats(),
            EcsStats {
                visible: first.visible.len(),
                ..EcsStats::default()
            }
        );
        assert_eq!(frame.instances_generation, first.instances_generation);
        assert_eq!(frame.lights_generation, first.lights_generation);
        assert_eq!(frame.visible, first.visible);
        assert_eq!(
            f.world.resource::<VisibleEntities>().entities,
            visible_before
        );
        // The frame shares the previous tables instead of copying them.
        assert!(Arc::ptr_eq(&frame.instances, &first.instances));
        assert!(Arc::ptr_eq(&frame.lights, &first.lights));
        assert!(Arc::ptr_eq(&frame.visible, &first.visible));
        assert!(Arc::ptr_eq(&frame.assets, &first.assets));
        // No light-list work either (`light_lists_updated` is 0 above).
        assert_eq!(
            frame.object_lights_generation,
            first.object_lights_generation
        );
        assert!(Arc::ptr_eq(&frame.object_lights, &first.object_lights));
    }
}

#[test]
fn moving_a_light_rewrites_only_that_light() {
    let mut f = Fixture::new();
    let first = f.run();
    let moved = 1; // a point light
    let e = f.lights[moved];
    let new_world = Mat4::from_translation(Vec3::new(2.0, 5.0, 1.0));
    f.set_transform(e, Transform::from_matrix(new_world));
    let frame = f.run();
    let stats = f.stats();
    assert_eq!(stats.lights_updated, 1);
    assert_eq!(stats.light_volumes_updated, 1);
    assert_eq!((stats.bounds_updated, stats.instances_updated), (0, 0));
    assert!(!stats.visibility_recomputed);
    assert!(frame.lights_generation > first.lights_generation);
    assert_eq!(frame.instances_generation, first.instances_generation);
    assert!(Arc::ptr_eq(&frame.instances, &first.instances));
    assert!(Arc::ptr_eq(&frame.visible, &first.visible));

    let expected = LightData::new(&f.scene.lights[moved].kind, &new_world);
    assert_light_close(&frame.lights[f.light_slot(e)], &expected, "moved light");
    assert_eq!(
        *f.world.get::<LightVolume>(e).unwrap(),
        LightVolume {
            center: Vec3::new(2.0, 5.0, 1.0),
            radius: 8.0
        }
    );
    f.scene.lights[moved].world = new_world;
    f.assert_matches_scene(&frame, &[], &[]);
}

#[test]
fn turning_a_spot_light_updates_its_volume() {
    let mut f = Fixture::new();
    f.run();
    let e = f.lights[2]; // the narrow spot, pointing down from (0, 8, 0)
    let t = f.world.get::<Transform>(e).copied().unwrap();
    let turned = t.looking_to(Vec3::X, Vec3::Y);
    f.set_transform(e, turned);
    let frame = f.run();
    assert_eq!(
        (f.stats().lights_updated, f.stats().light_volumes_updated),
        (1, 1)
    );
    let data = frame.lights[f.light_slot(e)];
    assert!(close_vec(data.direction, Vec3::X));
    let (center, radius) = spot_cone_bounding_sphere(Vec3::new(0.0, 8.0, 0.0), Vec3::X, 15.0, 0.4);
    let v = *f.world.get::<LightVolume>(e).unwrap();
    assert!(
        close_vec(v.center, center) && (v.radius - radius).abs() < 1e-4,
        "{v:?}"
    );
    assert!(
        v.radius < 15.0 * 0.6,
        "a narrow cone's sphere is much smaller than its range"
    );
}

#[test]
fn moving_an_object_rewrites_only_that_instance() {
    let mut f = Fixture::new();
    let first = f.run();
    let moved = 7;
    let e = f.instances[moved];
    let new_world =
        Mat4::from_rotation_translation(Quat::from_rotation_y(1.0), Vec3::new(1.5, 0.5, -1.0));
    f.set_transform(e, Transform::from_matrix(new_world));
    let frame = f.run();
    let stats = f.stats();
    assert_eq!((stats.bounds_updated, stats.instances_updated), (1, 1));
    assert_eq!((stats.lights_updated, stats.light_volumes_updated), (0, 0));
    assert!(stats.visibility_recomputed);
    assert!(frame.instances_generation > first.instances_generation);
    assert_eq!(frame.lights_generation, first.lights_generation);
    assert!(Arc::ptr_eq(&frame.lights, &first.lights));
    f.scene.instances[moved].world = new_world;
    f.assert_matches_scene(&frame, &[], &[]);
}

#[test]
fn rewriting_a_transform_with_its_old_value_changes_nothing_downstream() {
    let mut f = Fixture::new();
    let first = f.run();
    let e = f.instances[3];
    let t = *f.world.get::<Transform>(e).unwrap();
    f.set_transform(e, t); // marks the component changed
    let frame = f.run();
    let stats = f.stats();
    assert_eq!(stats.bounds_updated, 1, "the bounds are recomputed");
    assert_eq!(
        stats.instances_updated, 0,
        "but the slot already holds that value"
    );
    assert!(
        !stats.visibility_recomputed,
        "and the bounds did not change"
    );
    assert_eq!(frame.instances_generation, first.instances_generation);
}

#[test]
fn despawning_swap_removes_correctly() {
    let mut f = Fixture::new();
    let first = f.run();
    let n = first.instances.len();
    let l = first.lights.len();
    // An instance in the middle of the table, the one in the last slot, and a middle light.
    let middle = f.instances[4];
    let last_slot_entity = f.world.resource::<SlotTable<InstanceData>>().entities()[n - 1];
    let last = f
        .instances
        .iter()
        .position(|&e| e == last_slot_entity)
        .unwrap();
    assert_ne!(last, 4);
    f.world.despawn(middle);
    f.world.despawn(last_slot_entity);
    f.world.despawn(f.lights[2]);
    let frame = f.run();
    assert_eq!(frame.instances.len(), n - 2);
    assert_eq!(frame.lights.len(), l - 1);
    assert!(frame.instances_generation > first.instances_generation);
    assert!(frame.lights_generation > first.lights_generation);
    let stats = f.stats();
    assert_eq!((stats.instances_updated, stats.lights_updated), (0, 0));
    let instances = f.world.resource::<SlotTable<InstanceData>>();
    assert_eq!(
        (instances.slot(middle), instances.slot(last_slot_entity)),
        (None, None)
    );
    f.assert_matches_scene(&frame, &[4, last], &[2]);

    // Despawn everything else too; the tables empty out cleanly.
    for e in f.instances.clone().into_iter().chain(f.lights.clone()) {
        if f.world.get_entity(e).is_ok() {
            f.world.despawn(e);
        }
    }
    let frame = f.run();
    assert!(frame.instances.is_empty() && frame.lights.is_empty() && frame.visible.is_empty());
    assert_eq!(f.stats().visible, 0);
}

#[test]
fn object_leaving_the_frustum_disappears_from_visible() {
    let mut f = Fixture::new();
    let first = f.run();
    let i = 13; // the pillar at the origin
    let e = f.instances[i];
    let slot = f.instance_slot(e) as u32;
    assert!(first.visible.contains(&slot));
    let original = *f.world.get::<Transform>(e).unwrap();
    f.set_transform(e, original.with_translation(Vec3::new(0.0, 1.0, 30.0)));
    let frame = f.run();
    assert!(f.stats().visibility_recomputed);
    assert!(!frame.visible.contains(&slot));
    assert_eq!(frame.visible.len(), first.visible.len() - 1);
    assert_eq!(f.stats().visible, frame.visible.len());
    f.set_transform(e, original);
    let frame = f.run();
    assert!(frame.visible.contains(&slot));
    assert_eq!(frame.visible, first.visible);
}

#[test]
fn camera_and_render_size_changes_recull_without_rewriting_tables() {
    let mut f = Fixture::new();
    let first = f.run();
    // Turn the camera around: the culled crate behind it comes into view and the arena leaves.
    let cam = f.camera;
    let t = *f.world.get::<Transform>(cam).unwrap();
    f.set_transform(cam, t.looking_to(Vec3::Z, Vec3::Y));
    let frame = f.run();
    let stats = f.stats();
    assert!(stats.visibility_recomputed);
    assert_eq!((stats.instances_updated, stats.lights_updated), (0, 0));
    assert_eq!(frame.instances_generation, first.instances_generation);
    let hidden_behind = f.instance_slot(f.instances[26]) as u32;
    assert!(frame.visible.contains(&hidden_behind));
    let mut scene = f.scene.clone();
    scene.cameras[0].world = t.looking_to(Vec3::Z, Vec3::Y).to_matrix();
    f.scene = scene;
    f.assert_matches_scene(&frame, &[], &[]);

    f.world.resource_mut::<RenderSize>().width = 2 * W;
    let frame = f.run();
    assert!(f.stats().visibility_recomputed);
    assert_eq!(frame.view.width, 2 * W);
}

#[test]
fn losing_and_regaining_a_material_leaves_and_rejoins_the_table() {
    let mut f = Fixture::new();
    let first = f.run();
    let e = f.instances[13];
    f.world.entity_mut(e).remove::<MaterialHandle>();
    let frame = f.run();
    assert_eq!(frame.instances.len(), first.instances.len() - 1);
    assert!(
        f.world
            .resource::<SlotTable<InstanceData>>()
            .slot(e)
            .is_none()
    );
    f.assert_tables_consistent();
    let material = f.scene.instances[13].material;
    f.world.entity_mut(e).insert(MaterialHandle(material));
    let frame = f.run();
    assert_eq!(frame.instances.len(), first.instances.len());
    assert!(f.stats().visibility_recomputed);
    f.assert_matches_scene(&frame, &[], &[]);
}

#[test]
fn no_camera_means_no_frame() {
    let mut f = Fixture::new();
    f.run();
    f.world.despawn(f.camera);
    f.schedule.run(&mut f.world);
    assert!(f.world.resource::<ExtractedFrame>().0.is_none());
    assert!(f.world.resource::<VisibleEntities>().entities.is_empty());
}

#[test]
fn spawning_a_second_scene_offsets_asset_ids() {
    let mut f = Fixture::new();
    f.run();
    let second = arena();
    let spawned = spawn_scene(&mut f.world, &second);
    let frame = f.run();
    let (meshes, materials, textures) = (
        second.assets.meshes.len() as u32,
        second.assets.materials.len() as u32,
        second.assets.textures.len() as u32,
    );
    assert_eq!(frame.assets.meshes.len() as u32, 2 * meshes);
    assert_eq!(frame.assets.textures.len() as u32, 2 * textures);
    let wood = &frame.assets.materials[(materials + 1) as usize];
    assert_eq!(wood.name, "wood");
    assert_eq!(
        wood.base_color_texture.map(|t| t.texture),
        Some(TextureId(textures))
    );
    assert_eq!(frame.instances.len(), 2 * second.instances.len());
    for (i, &e) in spawned[..second.instances.len()].iter().enumerate() {
        let a = frame.instances[f.instance_slot(e)];
        let b = frame.instances[f.instance_slot(f.instances[i])];
        assert_eq!(a.mesh, MeshId(b.mesh.0 + meshes));
        assert_eq!(a.material, MaterialId(b.material.0 + materials));
        assert_eq!(a.bounds, b.bounds);
    }
    // The second scene's camera does not replace the view: the first camera stays.
    assert_eq!(
        frame.view.world_from_view,
        f.world.get::<Transform>(f.camera).unwrap().to_matrix()
    );
}

#[test]
fn sets_run_in_order() {
    #[derive(Resource, Default)]
    struct Order(Vec<&'static str>);

    let mut world = World::new();
    let mut schedule = Schedule::default();
    world.init_resource::<Order>();
    // Added before the plugin and in reverse, so only the set ordering can sort them.
    schedule.add_systems((
        (|mut o: ResMut<Order>, frame: Res<ExtractedFrame>| {
            assert!(frame.0.is_some(), "Render sees the extracted frame");
            o.0.push("render");
        })
        .in_set(LamplightSet::Render),
        (|mut o: ResMut<Order>| o.0.push("extract")).in_set(LamplightSet::Extract),
        (|mut o: ResMut<Order>, bounds: Query<&WorldBounds>| {
            assert!(
                bounds.iter().all(|b| !b.0.is_empty()),
                "Visibility sees computed bounds"
            );
            o.0.push("visibility");
        })
        .in_set(LamplightSet::Visibility),
        (|mut o: ResMut<Order>| o.0.push("bounds")).in_set(LamplightSet::Bounds),
    ));
    LamplightPlugin.install(&mut world, &mut schedule);
    spawn_scene(&mut world, &arena());
    for _ in 0..2 {
        schedule.run(&mut world);
        world.clear_trackers();
    }
    assert_eq!(
        world.resource::<Order>().0,
        [
            "bounds",
            "visibility",
            "extract",
            "render",
            "bounds",
            "visibility",
            "extract",
            "render"
        ]
    );
}

#[test]
fn spot_light_volumes_contain_their_cones() {
    let mut world = World::new();
    let mut schedule = Schedule::default();
    LamplightPlugin.install(&mut world, &mut schedule);
    let range = 9.0;
    let angles = [5f32, 20.0, 44.0, 45.0, 50.0, 75.0, 90.0];
    let transform =
        Transform::from_xyz(1.0, 2.0, 3.0).looking_to(Vec3::new(1.0, -2.0, 0.5), Vec3::Y);
    let entities: Vec<Entity> = angles
        .iter()
        .map(|deg| {
            world
                .spawn((
                    transform,
                    SpotLight {
                        color: Vec3::ONE,
                        intensity: 1.0,
                        range,
                        inner_angle: 0.5 * deg.to_radians(),
                        outer_angle: deg.to_radians(),
                        radius: 0.0,
                    },
                ))
                .id()
        })
        .collect();
    schedule.run(&mut world);
    let axis = transform.forward();
    let (u, v) = axis.any_orthonormal_pair();
    for (deg, e) in angles.into_iter().zip(entities) {
        let vol = *world.get::<LightVolume>(e).unwrap();
        let theta = deg.to_radians();
        assert!(vol.radius <= range + 1e-4, "{deg}°");
        let mut farthest = 0.0f32;
        for i in 0..=12 {
            let phi = theta * i as f32 / 12.0;
            for j in 0..24 {
                let a = std::f32::consts::TAU * j as f32 / 24.0;
                let dir = axis * phi.cos() + (u * a.cos() + v * a.sin()) * phi.sin();
                for k in 0..=6 {
                    let p = transform.translation + dir * (range * k as f32 / 6.0);
                    let d = p.distance(vol.center);
                    assert!(
                        d <= vol.radius + 1e-3,
                        "{deg}°: {p} outside {vol:?} by {}",
                        d - vol.radius
                    );
                    farthest = farthest.max(d);
                }
            }
        }
        assert!(
            farthest >= vol.radius - 1e-3,
            "{deg}°: the sphere is not tight"
        );
    }
}

#[test]
fn transform_helpers() {
    let m = Mat4::from_scale_rotation_translation(
        Vec3::new(2.0, 0.5, 1.5),
        Quat::from_euler(glam::EulerRot::YXZ, 0.7, -0.3, 1.2),
        Vec3::new(-1.0, 4.0, 2.5),
    );
    assert!(close_mat(&Transform::from_matrix(m).to_matrix(), &m));
    assert_eq!(Transform::IDENTITY.to_matrix(), Mat4::IDENTITY);
    assert_eq!(Transform::default(), Transform::IDENTITY);
    let t = Transform::from_xyz(1.0, 2.0, 3.0)
        .with_scale(Vec3::splat(2.0))
        .looking_at(Vec3::new(1.0, 2.0, -7.0), Vec3::Y);
    assert!(close_vec(t.forward(), Vec3::NEG_Z));
    let t = t.looking_at(Vec3::new(4.0, 6.0, 3.0), Vec3::Y);
    assert!(close_vec(t.forward(), Vec3::new(0.6, 0.8, 0.0)));
    // Matches glam's look-at for cameras.
    let eye = Vec3::new(0.0, 6.0, 14.0);
    let look = Mat4::look_at_rh(eye, Vec3::ZERO, Vec3::Y).inverse();
    let t = Transform::from_translation(eye).looking_at(Vec3::ZERO, Vec3::Y);
    assert!(close_mat(&t.to_matrix(), &look));
    let straight_down = Transform::IDENTITY.looking_to(Vec3::NEG_Y, Vec3::Y);
    assert!(
        close_vec(straight_down.forward(), Vec3::NEG_Y),
        "degenerate up still works"
    );
}

#[test]
fn tables_are_updated_in_place_when_no_one_holds_the_old_frame() {
    let mut f = Fixture::new();
    let before = Arc::as_ptr(&f.run().instances); // the frame is dropped right away
    let e = f.instances[5];
    let t = *f.world.get::<Transform>(e).unwrap();
    f.set_transform(e, t.with_translation(t.translation + Vec3::Y));
    f.schedule.run(&mut f.world);
    f.world.clear_trackers();
    let frame = f.frame();
    assert_eq!(f.stats().instances_updated, 1);
    assert_eq!(
        Arc::as_ptr(&frame.instances),
        before,
        "no copy of the instance table"
    );
}

#[test]
fn light_lists_follow_the_slot_tables_and_match_from_scene() {
    let mut f = Fixture::new();
    let frame = f.run();
    f.assert_light_lists_match_tables(&frame);
    assert_eq!(frame.object_lights.len(), frame.instances.len());
    assert!(frame.object_lights_generation > 0);
    // Indexed by slot, the ECS lists name the same scene lights as `from_scene`'s.
    let expected = FrameData::from_scene(&f.scene, W, H, SETTINGS);
    for (i, &e) in f.instances.iter().enumerate() {
        assert_eq!(
            f.scene_lights_of(&frame, e),
            expected.object_lights.for_object(i),
            "instance {i}"
        );
    }
    // Not trivial: the sun reaches everything, the point lights only some.
    let sun = 5;
    assert!((0..f.instances.len()).all(|i| expected.object_lights.for_object(i).contains(&sun)));
    let reached_by_first = (0..f.instances.len())
        .filter(|&i| expected.object_lights.for_object(i).contains(&0))
        .count();
    assert!(reached_by_first > 0 && reached_by_first < f.instances.len());
}

#[test]
fn moving_spawning_and_despawning_patch_the_light_lists() {
    let mut f = Fixture::new();
    let first = f.run();
    let n = first.instances.len();

    // One point light moves: only the lists near its old and new places are patched.
    let e = f.lights[1];
    f.set_transform(e, Transform::from_xyz(2.0, 2.0, 2.0));
    let frame = f.run();
    let stats = f.stats();
    assert!(!stats.light_lists_rebuilt);
    assert!(
        stats.light_lists_updated > 0 && stats.light_lists_updated < n,
        "{stats:?}"
    );
    assert!(frame.object_lights_generation > first.object_lights_generation);
    f.assert_light_lists_match_tables(&frame);

    // An object moves, and the narrow spot turns.
    let o = f.instances[7];
    f.set_transform(o, Transform::from_xyz(-3.0, 0.5, 3.0));
    let spot = f.lights[2];
    let t = *f.world.get::<Transform>(spot).unwrap();
    f.set_transform(spot, t.looking_to(Vec3::new(1.0, -1.0, 0.0), Vec3::Y));
    let frame = f.run();
    assert!(f.stats().light_lists_updated >= 1);
    f.assert_light_lists_match_tables(&frame);

    // Despawns swap-remove: the slots that received the last entries change meaning.
    f.world.despawn(f.instances[4]);
    f.world.despawn(f.lights[0]);
    let frame = f.run();
    assert_eq!(frame.object_lights.len(), n - 1);
    f.assert_light_lists_match_tables(&frame);

    // Spawns append.
    let mesh = f.scene.instances[1].mesh;
    let material = f.scene.instances[1].material;
    f.world.spawn((
        Transform::from_xyz(4.0, 1.0, -4.0),
        MeshHandle(mesh),
        MaterialHandle(material),
    ));
    f.world.spawn((
        Transform::from_xyz(4.0, 2.0, -3.0),
        PointLight {
            color: Vec3::ONE,
            intensity: 10.0,
            range: 3.0,
            radius: 0.0,
        },
    ));
    let frame = f.run();
    assert_eq!(frame.object_lights.len(), n);
    f.assert_light_lists_match_tables(&frame);
    let before = frame.object_lights.clone();
    let generation = frame.object_lights_generation;
    drop(frame);

    // A light that only changes colour, and a sun that turns, touch no list.
    f.world.get_mut::<PointLight>(f.lights[3]).unwrap().color = Vec3::X;
    let sun = f.lights[5];
    let t = *f.world.get::<Transform>(sun).unwrap();
    f.set_transform(sun, t.looking_to(Vec3::NEG_Y, Vec3::Z));
    let frame = f.run();
    assert_eq!(f.stats().lights_updated, 2);
    assert_eq!(f.stats().light_lists_updated, 0);
    assert_eq!(frame.object_lights_generation, generation);
    assert!(Arc::ptr_eq(&frame.object_lights, &before));
    f.assert_light_lists_match_tables(&frame);
}

#[test]
fn light_lists_set_runs_between_the_tables_and_the_frame() {
    #[derive(Resource, Default)]
    struct Seen(Vec<(usize, bool)>);

    let mut world = World::new();
    let mut schedule = Schedule::default();
    world.init_resource::<Seen>();
    schedule.add_systems(
        (|mut seen: ResMut<Seen>,
          instances: Res<SlotTable<InstanceData>>,
          frame: Res<ExtractedFrame>| {
            seen.0.push((instances.len(), frame.0.is_some()));
        })
        .in_set(LamplightSet::LightLists),
    );
    LamplightPlugin.install(&mut world, &mut schedule);
    let scene = arena();
    spawn_scene(&mut world, &scene);
    for _ in 0..2 {
        schedule.run(&mut world);
        world.clear_trackers();
    }
    // The tables are already filled, and the frame is not built yet (the previous one
    // was released).
    let n = scene.instances.len();
    assert_eq!(world.resource::<Seen>().0, [(n, false), (n, false)]);
    assert!(world.resource::<ExtractedFrame>().0.is_some());
}

/// Two `ImageView` cameras beside the main one: each renders its own size and settings
/// into its own image, in order, and matches the same camera rendered as a main view.
#[test]
fn image_view_cameras_render_their_own_images_in_order() {
    use lamplight::ecs::{ImageView, ViewImages};
    use lamplight::frame::DebugView;
    use lamplight::render::HeadlessRenderer;
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/arena_64.gltf");
    let scene = lamplight::scene::load_gltf(&path).unwrap();
    let ctx = lamplight::render::GpuContext::headless().unwrap();
    let top = Transform {
        translation: glam::Vec3::new(0.0, 40.0, 0.01),
        rotation: glam::Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2),
        scale: glam::Vec3::ONE,
    };
    let albedo = Camera {
        settings: ViewSettings {
            debug_view: DebugView::Albedo,
            ..ViewSettings::default()
        },
        ..Camera::default()
    };
    let mut app = SceneApp::new(&scene, 96, 54);
    app.set_output(RenderOutput::Headless(Box::new(HeadlessRenderer::new(
        &ctx,
    ))));
    let second = app
        .world
        .spawn((
            top,
            albedo,
            ImageView {
                width: 40,
                height: 40,
                order: 2,
            },
        ))
        .id();
    let first = app
        .world
        .spawn((
            top,
            Camera::default(),
            ImageView {
                width: 64,
                height: 48,
                order: 1,
            },
        ))
        .id();
    app.update();
    app.update();
    let main = app.last_frame().stats.clone().unwrap();
    assert_eq!((main.width, main.height), (96, 54));
    let images = app.world.resource::<ViewImages>();
    let a = images.get(first).unwrap().stats.clone().unwrap();
    let b = images.get(second).unwrap().stats.clone().unwrap();
    assert_eq!((a.width, a.height, b.width, b.height), (64, 48, 40, 40));
    assert!(b.pass("debug_view").unwrap().ran && !a.pass("debug_view").unwrap().ran);
    let top_lit = images.read(&ctx, first).unwrap();
    let top_albedo = images.read(&ctx, second).unwrap();

    // The same top-down camera as the main view of an app of its own.
    let mut alone = SceneApp::new(&scene, 64, 48);
    alone.set_output(RenderOutput::Headless(Box::new(HeadlessRenderer::new(
        &ctx,
    ))));
    alone.set_camera_transform(top);
    alone.update();
    let want = match alone.output_mut().as_deref() {
        Some(RenderOutput::Headless(r)) => r.read_image().unwrap(),
        _ => unreachable!(),
    };
    assert!(
        top_lit == want,
        "the image view differs from the same camera as a main view"
    );
    // A wrong view fails the comparison: the albedo view of the same camera is not it.
    assert_ne!(top_albedo.dimensions(), want.dimensions());
    let mean = |img: &image::RgbaImage| {
        img.pixels()
            .map(|p| p[0] as u64 + p[1] as u64 + p[2] as u64)
            .sum::<u64>()
            / img.len() as u64
    };
    assert!(
        mean(&top_lit) > 5 && mean(&top_albedo) > 5,
        "black view images"
    );
}
