//! The `bevy_app` plugin: systems in `PostUpdate` or a named schedule, trackers cleared by
//! the App, required components, camera feature components, frame stats as a message,
//! and the headless runner of `LamplightWindowPlugin`.

use bevy_app::prelude::*;
use bevy_ecs::prelude::*;
use bevy_ecs::schedule::ScheduleLabel;
use glam::Vec3;
use lamplight::ecs::HeadlessRun;
use lamplight::ecs::prelude::*;
use lamplight::frame::{Exposure, ShadowFilter};
use lamplight::scene::{Assets, MeshData};
use std::sync::Arc;

fn assets() -> AssetStore {
    let mut assets = Assets::default();
    let quad = MeshData::new(
        "quad",
        vec![
            [-5.0, 0.0, -5.0],
            [5.0, 0.0, -5.0],
            [5.0, 0.0, 5.0],
            [-5.0, 0.0, 5.0],
        ],
        None,
        None,
        vec![0, 2, 1, 0, 3, 2],
    );
    assets.add_mesh(quad);
    assets.add_material(Default::default());
    AssetStore(Arc::new(assets))
}

fn point_light() -> PointLight {
    PointLight {
        color: Vec3::ONE,
        intensity: 40.0,
        range: 8.0,
        radius: 0.0,
    }
}

/// An App with the plugin, a floor, a light and a camera looking down at the floor.
fn app_with(plugin: impl Plugin) -> (App, Entity, Entity) {
    let mut app = App::new();
    app.add_plugins(plugin);
    app.insert_resource(assets());
    app.insert_resource(RenderSize {
        width: 96,
        height: 64,
    });
    let world = app.world_mut();
    world.spawn((
        MeshHandle(lamplight::scene::MeshId(0)),
        MaterialHandle(lamplight::scene::MaterialId(0)),
    ));
    let light = world
        .spawn((Transform::from_xyz(0.0, 2.0, 0.0), point_light()))
        .id();
    let camera = world
        .spawn((
            Transform::from_xyz(0.0, 6.0, 6.0).looking_at(Vec3::ZERO, Vec3::Y),
            Camera::default(),
        ))
        .id();
    (app, light, camera)
}

fn frame(app: &App) -> lamplight::frame::FrameData {
    app.world()
        .resource::<ExtractedFrame>()
        .0
        .clone()
        .expect("a camera is spawned")
}

#[derive(Component)]
struct Mover;

fn move_up(mut q: Query<&mut Transform, With<Mover>>) {
    for mut t in &mut q {
        t.translation.y += 1.0;
    }
}

#[test]
fn plugin_extracts_in_post_update_after_update_systems() {
    let (mut app, light, _) = app_with(LamplightPlugin);
    app.world_mut().entity_mut(light).insert(Mover);
    app.add_systems(Update, move_up);
    app.update();
    let f = frame(&app);
    assert_eq!(
        (f.instances.len(), f.lights.len(), f.visible.len()),
        (1, 1, 1)
    );
    // Update ran before PostUpdate: the frame already has the moved light.
    assert_eq!(f.lights[0].position, Vec3::new(0.0, 3.0, 0.0));
    app.update();
    assert_eq!(frame(&app).lights[0].position, Vec3::new(0.0, 4.0, 0.0));

    // Despawns are seen through the App's tracker handling, frames later too.
    app.world_mut().despawn(light);
    app.update();
    assert_eq!(frame(&app).lights.len(), 0);
    for _ in 0..3 {
        app.world_mut()
            .spawn((Transform::from_xyz(0.0, 1.0, 0.0), point_light()));
        app.update();
        let e = app
            .world_mut()
            .query_filtered::<Entity, With<PointLight>>()
            .single(app.world())
            .unwrap();
        app.world_mut().despawn(e);
        app.update();
        assert_eq!(frame(&app).lights.len(), 0);
    }
}

#[derive(ScheduleLabel, Clone, Debug, PartialEq, Eq, Hash)]
struct RenderLater;

#[test]
fn plugin_in_a_named_schedule_runs_only_there() {
    let (mut app, _, _) = app_with(LamplightPlugin::in_schedule(RenderLater));
    app.update();
    assert!(app.world().resource::<ExtractedFrame>().0.is_none());
    app.world_mut().run_schedule(RenderLater);
    assert_eq!(frame(&app).lights.len(), 1);
}

#[test]
#[should_panic(expected = "already added")]
fn the_plugin_cannot_be_added_twice() {
    let mut app = App::new();
    app.add_plugins(LamplightPlugin);
    app.add_plugins(LamplightPlugin::in_schedule(RenderLater));
}

#[test]
fn required_components_and_visibility() {
    let (mut app, light, _) = app_with(LamplightPlugin);
    app.update();
    // `#[require]` gave the light a Visibility and a LightVolume.
    let e = app.world().entity(light);
    assert_eq!(e.get::<Visibility>(), Some(&Visibility::Visible));
    assert!(e.get::<LightVolume>().is_some());

    app.world_mut().entity_mut(light).insert(Visibility::Hidden);
    let mesh = app
        .world_mut()
        .query_filtered::<Entity, With<MeshHandle>>()
        .single(app.world())
        .unwrap();
    app.world_mut().entity_mut(mesh).insert(Visibility::Hidden);
    app.update();
    let f = frame(&app);
    assert_eq!(
        (f.lights.len(), f.instances.len(), f.visible.len()),
        (0, 0, 0)
    );

    app.world_mut()
        .entity_mut(light)
        .insert(Visibility::Visible);
    app.world_mut().entity_mut(mesh).remove::<Visibility>();
    app.update();
    let f = frame(&app);
    assert_eq!(
        (f.lights.len(), f.instances.len(), f.visible.len()),
        (1, 1, 1)
    );
}

#[test]
fn camera_features_are_components() {
    let (mut app, _, camera) = app_with(LamplightPlugin);
    app.update();
    let s = frame(&app).view.settings;
    assert_eq!(
        s.shadows.filter,
        ShadowFilter::Off,
        "no CameraShadows: no shadows"
    );
    assert_eq!(
        s.exposure,
        Exposure::Manual(1.0),
        "no CameraExposure: exposure 1"
    );

    app.world_mut().entity_mut(camera).insert((
        CameraShadows::default(),
        CameraExposure(Exposure::Ev100(2.0)),
    ));
    app.update();
    let s = frame(&app).view.settings;
    assert_eq!(s.shadows.filter, ShadowFilter::Auto);
    assert_eq!(s.exposure, Exposure::Ev100(2.0));

    app.world_mut().entity_mut(camera).remove::<CameraShadows>();
    app.update();
    assert_eq!(frame(&app).view.settings.shadows.filter, ShadowFilter::Off);
}

#[derive(Resource, Default)]
struct Seen(Vec<u32>);

fn count_frames(mut reader: MessageReader<FrameRendered>, mut seen: ResMut<Seen>) {
    seen.0.extend(reader.read().map(|m| m.stats.lights));
}

#[test]
fn frame_stats_arrive_as_a_message_and_a_resource() {
    let ctx = lamplight::render::GpuContext::headless().expect("lavapipe");
    let (mut app, _, _) = app_with(LamplightPlugin);
    app.init_resource::<Seen>();
    app.add_systems(Last, count_frames);
    app.update();
    assert!(
        app.world().resource::<Seen>().0.is_empty(),
        "no output, no frame"
    );
    app.insert_resource(RenderOutput::Headless(Box::new(
        lamplight::render::HeadlessRenderer::new(&ctx),
    )));
    app.update();
    app.update();
    assert_eq!(app.world().resource::<Seen>().0, vec![1, 1]);
    let last = app.world().resource::<LastFrameStats>();
    assert_eq!(
        last.stats.as_ref().map(|s| (s.width, s.height)),
        Some((96, 64))
    );
}

fn orbit(time: Res<FrameTime>, mut q: Query<&mut Transform, With<PointLight>>) {
    for mut t in &mut q {
        t.translation = Vec3::new(3.0 * time.elapsed.cos(), 2.0, 3.0 * time.elapsed.sin());
    }
}

#[test]
fn headless_runner_writes_the_last_frame_and_per_frame_stats() {
    let dir = std::env::temp_dir().join(format!("lamplight-plugin-{}", std::process::id()));
    let run = HeadlessRun {
        frames: 3,
        png: dir.join("frame.png"),
        stats: dir.join("frame.json"),
        step: 0.5,
    };
    let (mut app, _, _) = app_with(LamplightPlugin);
    app.add_plugins(LamplightWindowPlugin {
        headless: Some(run.clone()),
        size: (96, 64),
        ..Default::default()
    });
    app.add_systems(Update, orbit);
    assert_eq!(app.run(), AppExit::Success);

    let img = image::open(&run.png).unwrap().to_rgba8();
    assert_eq!(img.dimensions(), (96, 64));
    let mean = img.pixels().map(|p| p[0] as f64).sum::<f64>() / (96.0 * 64.0);
    assert!(
        mean > 2.0 && mean < 250.0,
        "the floor is lit: mean red {mean}"
    );
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&run.stats).unwrap()).unwrap();
    let frames = json["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 3);
    let moved: Vec<u64> = frames
        .iter()
        .map(|f| f["lights_moved"].as_u64().unwrap())
        .collect();
    assert_eq!(moved, vec![0, 1, 1], "the orbiting light moves every frame");
    assert_eq!(frames[2]["stats"]["width"].as_u64(), Some(96));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn runner_arguments_are_checked() {
    let args =
        |a: &[&str]| LamplightWindowPlugin::default().parse_args(a.iter().map(|s| s.to_string()));
    let p = args(&[
        "--headless",
        "--frames",
        "4",
        "--out",
        "x/y.png",
        "--size",
        "64x32",
    ])
    .unwrap();
    let run = p.headless.unwrap();
    assert_eq!((run.frames, p.size), (4, (64, 32)));
    assert_eq!(run.stats, std::path::PathBuf::from("x/y.json"));
    assert_eq!(args(&["--frames", "9"]).unwrap().frames, 9);
    assert!(args(&[]).unwrap().headless.is_none());
    let e = args(&["--frames", "many"]).unwrap_err().to_string();
    assert!(e.contains("many") && e.contains("frame count"), "{e}");
    assert!(args(&["--size", "0x5"]).is_err());
    assert!(
        args(&["--frames"])
            .unwrap_err()
            .to_string()
            .contains("needs a value")
    );
    assert!(
        args(&["--fast"])
            .unwrap_err()
            .to_string()
            .contains("--fast")
    );
}

#[test]
fn docs_plugin_md_shows_the_minimal_game_as_it_is() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let doc = std::fs::read_to_string(root.join("docs/plugin.md")).unwrap();
    let example = std::fs::read_to_string(root.join("examples/minimal_game.rs")).unwrap();
    let start = doc.find("```rust\n").expect("a rust block") + "```rust\n".len();
    let block = &doc[start..start + doc[start..].find("```").unwrap()];
    let code = &example[example.find("use bevy_app").unwrap()..];
    assert_eq!(
        block, code,
        "docs/plugin.md's minimal game differs from the example"
    );
    assert!(example.lines().count() <= 40);
}
