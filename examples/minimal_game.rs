//! The smallest lamplight game on bevy_app (docs/plugin.md): a glTF room, a light
//! circling in it, shadows on. `-- --headless --frames 3 --out out/m.png`: no window.
use bevy_app::prelude::*;
use bevy_ecs::prelude::*;
use glam::Vec3;
use lamplight::ecs::prelude::*;

#[derive(Component)]
struct Circling;

fn circle(time: Res<FrameTime>, mut q: Query<&mut Transform, With<Circling>>) {
    let (s, c) = time.elapsed.sin_cos();
    for mut t in &mut q {
        t.translation = Vec3::new(0.28 + 0.15 * c, 0.45, 0.28 + 0.15 * s);
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = std::env::args().skip(1);
    let window = LamplightWindowPlugin::new("minimal").parse_args(args)?;
    let mut app = App::new();
    app.add_plugins((LamplightPlugin, window));
    app.add_systems(Update, circle);
    let scene = lamplight::scene::load_gltf("assets/scenes/cornell_box.gltf".as_ref())?;
    let world = app.world_mut();
    let camera = *spawn_scene(world, &scene).last().expect("a camera");
    world.entity_mut(camera).insert(CameraShadows::default());
    let light = PointLight::new(Vec3::ONE, 0.05, 2.0);
    let shadows = CastsShadows(lamplight::frame::ShadowSettings::on(512));
    world.spawn((light, shadows, Circling));
    match app.run() {
        AppExit::Success => Ok(()),
        AppExit::Error(code) => Err(format!("exit code {code}").into()),
    }
}
