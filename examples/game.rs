//! A small playable scene on the `bevy_app` plugin: a courtyard from glTF
//! (`assets/scenes/courtyard.gltf`), lit from a bake that `bake::bake_if_changed` keeps up
//! to date, with about a thousand moving point lights (flickering wall torches, swaying
//! lanterns, and the projectiles you fire), three shadowed searchlights, first-person
//! controls and a HUD. The game writes no window or renderer code: `LamplightWindowPlugin`
//! runs it.
//!
//! `cargo run --release --example game` (WASD move, Shift run, click to capture the
//! mouse and look, click or Space fires, M next lighting method, Esc frees the mouse,
//! then quits). `-- --headless --frames N [--out F.png]` renders N frames without a
//! window and writes the last one and the stats (`F.json`).

use bevy_app::prelude::*;
use bevy_ecs::prelude::*;
use glam::{EulerRot, Quat, Vec3};
use lamplight::bake::{BakeSettings, Selection};
use lamplight::ecs::apply_lightmaps;
use lamplight::ecs::prelude::*;
use lamplight::frame::{Exposure, ShadowSettings};
use lamplight::render::graph::InsertPoint;
use lamplight::render::passes::hud::{HudPass, HudText};
use std::path::{Path, PathBuf};

/// The scene, relative to the crate root.
pub const SCENE: &str = "assets/scenes/courtyard.gltf";
/// Half-size of the yard, as `make_courtyard.py` builds it.
const YARD: f32 = 16.0;
const EYE: f32 = 1.7;
pub const TORCHES: usize = 256;
pub const LANTERNS: usize = 24 * 24;
/// Most projectiles alive at once (the oldest goes when a new one is fired).
pub const MAX_SHOTS: usize = 200;

/// Small enough to bake in seconds on two cores.
pub fn bake_settings() -> BakeSettings {
    BakeSettings {
        texels_per_unit: 3.0,
        samples: 64,
        bounces: 1,
        denoise: true,
        statics: Selection::Extras,
        lights: Selection::Extras,
        ..Default::default()
    }
}

/// Where the bake is kept between runs.
pub fn bake_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("target/lamplight-bake/courtyard")
}

#[derive(Component)]
struct Player {
    yaw: f32,
    pitch: f32,
}

#[derive(Component)]
struct Torch {
    base: Vec3,
    seed: f32,
}

#[derive(Component)]
struct Lantern {
    base: Vec3,
    seed: f32,
}

#[derive(Component)]
struct Shot {
    velocity: Vec3,
    age: f32,
    born: u64,
}

#[derive(Component)]
struct Searchlight {
    phase: f32,
}

#[derive(Resource)]
struct Hud(HudText);

/// What the HUD says about the bake, and the fire cooldown.
#[derive(Resource, Default)]
struct GameState {
    bake: String,
    cooldown: f32,
    fired: u64,
    smoothed_ms: f32,
}

/// The game's App: the bake checked (and redone if the scene changed), the scene
/// spawned and lit from it, the moving lights, and the systems. `window` says how it
/// runs (a window, or headless).
pub fn build(window: LamplightWindowPlugin) -> Result<App, Box<dyn std::error::Error>> {
    let scene_path = Path::new(env!("CARGO_MANIFEST_DIR")).join(SCENE);
    let report = lamplight::bake::bake_if_changed(&scene_path, &bake_dir(), &bake_settings())?;
    let bake = if report.baked {
        format!("baked in {:.2} s", report.seconds)
    } else {
        format!("up to date ({:.2} s check)", report.seconds)
    };
    println!("bake of {SCENE}: {bake} -> {}", bake_dir().display());
    let scene = lamplight::scene::load_gltf(&scene_path)?;
    let lightmaps = lamplight::bake::load_frame_lightmaps(&scene, &bake_dir())?;

    let mut app = App::new();
    app.add_plugins((LamplightPlugin, window));
    let world = app.world_mut();
    let spawned = spawn_scene(world, &scene);
    let (n, l) = (scene.instances.len(), scene.lights.len());
    apply_lightmaps(world, &spawned[..n], &spawned[n..n + l], Some(&lightmaps));
    let camera = spawned[n + l];
    let (yaw, pitch, _) = world
        .get::<Transform>(camera)
        .expect("the scene's camera")
        .rotation
        .to_euler(EulerRot::YXZ);
    world.entity_mut(camera).insert((
        Player { yaw, pitch },
        CameraShadows::default(),
        CameraExposure(Exposure::Auto(Default::default())),
    ));
    spawn_lights(world);
    let hud = HudText::default();
    hud.set(vec![format!("lamplight game - bake {bake}")]);
    world.insert_resource(Hud(hud));
    world.insert_resource(GameState {
        bake,
        ..Default::default()
    });

    app.add_systems(
        Update,
        (
            player_controls,
            fire,
            move_shots,
            flicker_torches,
            sway_lanterns,
            sweep_searchlights,
        )
            .chain(),
    );
    app.add_systems(PostUpdate, install_hud.before(LamplightSet::Render));
    app.add_systems(Last, update_hud);
    Ok(app)
}

/// A small deterministic hash noise in 0..1.
fn noise(x: f32) -> f32 {
    let s = (x * 12.9898).sin() * 43758.547;
    s - s.floor()
}

fn spawn_lights(world: &mut World) {
    // Torches along the inner faces of the outer walls.
    let per_side = TORCHES / 4;
    for side in 0..4 {
        for i in 0..per_side {
            let t = -YARD + (i as f32 + 0.5) * (2.0 * YARD / per_side as f32);
            let inset = YARD - 0.25;
            let base = match side {
                0 => Vec3::new(t, 2.4, inset),
                1 => Vec3::new(t, 2.4, -inset),
                2 => Vec3::new(inset, 2.4, t),
                _ => Vec3::new(-inset, 2.4, t),
            };
            world.spawn((
                Transform::from_translation(base),
                PointLight {
                    color: Vec3::new(1.0, 0.48, 0.16),
                    intensity: 4.0,
                    range: 3.0,
                    radius: 0.0,
                },
                Torch {
                    base,
                    seed: (side * per_side + i) as f32,
                },
            ));
        }
    }
    // Festival lanterns on strings over the yard.
    let side = (LANTERNS as f32).sqrt() as usize;
    for i in 0..LANTERNS {
        let (x, z) = (i % side, i / side);
        let at = |k: usize| -YARD + 1.0 + (k as f32 + 0.5) * ((2.0 * YARD - 2.0) / side as f32);
        let base = Vec3::new(at(x), 2.2 + 0.3 * noise(i as f32 * 0.7), at(z));
        let hue = noise(i as f32 * 1.3) * 6.0;
        let color = Vec3::new(
            (hue - 3.0).abs() - 1.0,
            2.0 - (hue - 2.0).abs(),
            2.0 - (hue - 4.0).abs(),
        )
        .clamp(Vec3::ZERO, Vec3::ONE)
            * 0.8
            + Vec3::splat(0.2);
        world.spawn((
            Transform::from_translation(base),
            PointLight {
                color,
                intensity: 2.0,
                range: 2.8,
                radius: 0.0,
            },
            Lantern {
                base,
                seed: i as f32,
            },
        ));
    }
    // Searchlights on the wall tops and the roof between the rooms.
    for (k, p) in [
        Vec3::new(-15.0, 4.9, 15.0),
        Vec3::new(15.0, 4.9, 15.0),
        Vec3::new(0.0, 3.9, -12.0),
    ]
    .into_iter()
    .enumerate()
    {
        world.spawn((
            Transform::from_translation(p).looking_at(Vec3::new(0.0, 0.0, 4.0), Vec3::Y),
            SpotLight {
                color: Vec3::new(0.8, 0.9, 1.0),
                intensity: 400.0,
                range: 40.0,
                inner_angle: 0.18,
                outer_angle: 0.3,
                radius: 0.0,
            },
            CastsShadows(ShadowSettings::on(512)),
            Searchlight {
                phase: k as f32 * 2.1,
            },
        ));
    }
}

fn player_controls(
    time: Res<FrameTime>,
    input: Res<Input>,
    mut q: Query<(&mut Player, &mut Transform, &mut Camera)>,
) {
    let Ok((mut player, mut t, mut camera)) = q.single_mut() else {
        return;
    };
    let look = input.mouse_delta * 0.0025;
    let turn = |a: KeyCode, b: KeyCode| (input.pressed(a) as i32 - input.pressed(b) as i32) as f32;
    player.yaw -= look.x + turn(KeyCode::ArrowRight, KeyCode::ArrowLeft) * 1.8 * time.delta;
    player.pitch = (player.pitch - look.y
        + turn(KeyCode::ArrowUp, KeyCode::ArrowDown) * 1.8 * time.delta)
        .clamp(-1.4, 1.4);
    let rotation = Quat::from_euler(EulerRot::YXZ, player.yaw, player.pitch, 0.0);
    let flat = Quat::from_rotation_y(player.yaw);
    let forward = flat * Vec3::NEG_Z;
    let right = flat * Vec3::X;
    let speed = if input.pressed(KeyCode::ShiftLeft) {
        10.0
    } else {
        4.5
    };
    let step = (forward * turn(KeyCode::KeyW, KeyCode::KeyS)
        + right * turn(KeyCode::KeyD, KeyCode::KeyA))
    .normalize_or_zero()
        * speed
        * time.delta;
    let mut p = t.translation + step;
    p.x = p.x.clamp(-YARD + 0.4, YARD - 0.4);
    p.z = p.z.clamp(-YARD + 0.4, YARD - 0.4);
    p.y = EYE;
    let next = Transform::from_translation(p).with_rotation(rotation);
    // Write only on change, so a still camera keeps culling cached.
    if *t != next {
        *t = next;
    }
    if input.just_pressed(KeyCode::KeyM) {
        let next = camera.settings.lighting.next();
        camera.settings.lighting = next;
    }
}

fn fire(
    mut commands: Commands,
    time: Res<FrameTime>,
    input: Res<Input>,
    mode: Res<RunMode>,
    mut state: ResMut<GameState>,
    player: Query<&Transform, With<Player>>,
    shots: Query<(Entity, &Shot)>,
) {
    let Ok(eye) = player.single() else { return };
    state.cooldown -= time.delta;
    // Headless runs fire on their own, a volley each frame, so that tests see shots.
    let volley = match *mode {
        RunMode::Headless(_) => 6,
        RunMode::Window => {
            let trigger = input.button_just_pressed(MouseButton::Left)
                || (input.pressed(KeyCode::Space) || input.button(MouseButton::Left))
                    && state.cooldown <= 0.0;
            if trigger { 1 } else { 0 }
        }
    };
    if volley == 0 {
        return;
    }
    state.cooldown = 0.08;
    let alive: Vec<(Entity, u64)> = shots.iter().map(|(e, s)| (e, s.born)).collect();
    let excess = (alive.len() + volley).saturating_sub(MAX_SHOTS);
    if excess > 0 {
        let mut oldest = alive;
        oldest.sort_by_key(|(_, born)| *born);
        for (e, _) in oldest.into_iter().take(excess) {
            commands.entity(e).despawn();
        }
    }
    for k in 0..volley {
        state.fired += 1;
        let spread = if volley > 1 {
            Quat::from_rotation_y((k as f32 - (volley - 1) as f32 * 0.5) * 0.12)
        } else {
            Quat::IDENTITY
        };
        let dir = spread * eye.forward();
        let hue = noise(state.fired as f32);
        commands.spawn((
            Transform::from_translation(eye.translation + dir * 1.5 - Vec3::Y * 0.3),
            PointLight {
                color: Vec3::new(0.3 + 0.7 * hue, 0.7, 1.0 - 0.6 * hue),
                intensity: 3.0,
                range: 4.0,
                radius: 0.0,
            },
            Shot {
                velocity: dir * 16.0 + Vec3::Y * 2.0,
                age: 0.0,
                born: state.fired,
            },
        ));
    }
}

fn move_shots(
    mut commands: Commands,
    time: Res<FrameTime>,
    mut shots: Query<(Entity, &mut Shot, &mut Transform)>,
) {
    let dt = time.delta;
    for (e, mut s, mut t) in &mut shots {
        s.age += dt;
        if s.age > 4.0 {
            commands.entity(e).despawn();
            continue;
        }
        s.velocity.y -= 6.0 * dt;
        let mut p = t.translation + s.velocity * dt;
        // Bounce off the floor and the outer walls, losing a little each time.
        if p.y < 0.15 {
            p.y = 0.15;
            s.velocity.y = s.velocity.y.abs() * 0.7;
        }
        for axis in [0, 2] {
            if p[axis].abs() > YARD - 0.15 {
                p[axis] = p[axis].signum() * (YARD - 0.15);
                s.velocity[axis] = -s.velocity[axis] * 0.8;
            }
        }
        t.translation = p;
    }
}

fn flicker_torches(time: Res<FrameTime>, mut q: Query<(&Torch, &mut Transform, &mut PointLight)>) {
    let t = time.elapsed;
    for (torch, mut tr, mut light) in &mut q {
        let f = (t * 9.0 + torch.seed * 1.7).sin() * 0.5
            + (t * 23.0 + torch.seed * 3.1).sin() * 0.3
            + (t * 41.0 + torch.seed).sin() * 0.2;
        light.intensity = 4.0 * (1.0 + 0.25 * f);
        tr.translation = torch.base + Vec3::new(0.0, 0.04 * f, 0.0);
    }
}

fn sway_lanterns(time: Res<FrameTime>, mut q: Query<(&Lantern, &mut Transform)>) {
    let t = time.elapsed;
    for (lantern, mut tr) in &mut q {
        let phase = t * 1.3 + lantern.seed * 0.37;
        tr.translation = lantern.base
            + Vec3::new(
                0.25 * phase.sin(),
                0.05 * (2.0 * phase).sin(),
                0.2 * (phase * 0.8).cos(),
            );
    }
}

fn sweep_searchlights(time: Res<FrameTime>, mut q: Query<(&Searchlight, &mut Transform)>) {
    let t = time.elapsed * 0.35;
    for (s, mut tr) in &mut q {
        let a = t + s.phase;
        let target = Vec3::new(9.0 * a.cos(), 0.0, 3.0 + 9.0 * (a * 1.3).sin());
        *tr = tr.looking_at(target, Vec3::Y);
    }
}

/// Adds the HUD pass to the renderer once the runner has made one.
fn install_hud(output: Option<ResMut<RenderOutput>>, hud: Res<Hud>, mut done: Local<bool>) {
    if *done {
        return;
    }
    if let Some(mut output) = output {
        output
            .renderer_mut()
            .add_pass(InsertPoint::End, Box::new(HudPass::new(hud.0.clone())));
        *done = true;
    }
}

fn update_hud(
    time: Res<FrameTime>,
    last: Res<LastFrameStats>,
    hud: Res<Hud>,
    mut state: ResMut<GameState>,
    lights: Query<(Has<Torch>, Has<Lantern>, Has<Shot>), With<PointLight>>,
    spots: Query<(), With<SpotLight>>,
) {
    let ms = time.real_delta * 1e3;
    state.smoothed_ms = if state.smoothed_ms == 0.0 {
        ms
    } else {
        state.smoothed_ms * 0.9 + ms * 0.1
    };
    let (mut torches, mut lanterns, mut shots) = (0, 0, 0);
    for (t, l, s) in &lights {
        torches += t as usize;
        lanterns += l as usize;
        shots += s as usize;
    }
    let spots = spots.iter().count();
    let (method, gpu, cpu) = last.stats.as_ref().map_or(("-", 0.0, 0.0), |s| {
        (
            s.method,
            s.passes.iter().filter_map(|p| p.ms).sum::<f64>(),
            s.wall_ms,
        )
    });
    hud.0.set(vec![
        format!(
            "frame {:.1} ms ({:.0} fps)   render {cpu:.1} ms   GPU passes {gpu:.1} ms",
            state.smoothed_ms,
            1e3 / state.smoothed_ms.max(0.01)
        ),
        format!("lighting: {method}   (M: next method)"),
        format!(
            "lights: {}   {torches} torches, {lanterns} lanterns, {shots} shots, {spots} shadowed spots",
            torches + lanterns + shots + spots
        ),
        format!("static light: lightmaps, bake {}", state.bake),
        "WASD move, Shift run, click: capture mouse + fire, Space fire, Esc quit".to_string(),
    ]);
}

#[allow(dead_code)]
fn main() -> std::process::ExitCode {
    let window =
        LamplightWindowPlugin::new("lamplight - courtyard").parse_args(std::env::args().skip(1));
    let window = match window {
        Ok(w) => w,
        Err(e) => {
            eprintln!("game: {e}");
            return std::process::ExitCode::from(2);
        }
    };
    let mut app = match build(window) {
        Ok(app) => app,
        Err(e) => {
            eprintln!("game: {e}");
            return std::process::ExitCode::FAILURE;
        }
    };
    match app.run() {
        AppExit::Success => std::process::ExitCode::SUCCESS,
        AppExit::Error(code) => std::process::ExitCode::from(code.get()),
    }
}
