//! The arena demo: many moving point lights in a window with a fly camera, debug
//! views and lighting methods on keys. Without a display it renders headless to a PNG
//! and says so. `lamplight` (no arguments) and `examples/many_lights.rs` run it. It can
//! also show a glTF scene instead, lit from a bake of it (its baked lights stay put,
//! the others move).

use crate::ecs::{RenderOutput, SceneApp, Transform};
use crate::frame::{Exposure, LightingMethod, Tonemap, ViewSettings};
use crate::render::surface::SurfaceOutput;
use crate::render::{GpuContext, HeadlessRenderer};
use crate::scene::{ArenaLayout, Scene, arena_scene};
use glam::{EulerRot, Quat, Vec3};
use std::collections::HashSet;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;
use winit::application::ApplicationHandler;
use winit::event::{ElementState, MouseButton, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{KeyCode, PhysicalKey};
use winit::window::{Window, WindowId};

/// What the demo shows and for how long.
#[derive(Clone, Debug)]
pub struct DemoOptions {
    /// Number of moving point lights in the arena.
    pub lights: usize,
    /// Render headless to `out` even when a display is available.
    pub headless: bool,
    pub out: PathBuf,
    /// Window or headless image size.
    pub size: (u32, u32),
    /// Quit after this many frames (0: run until closed); headless renders at least one.
    pub frames: u64,
    /// The lighting method to start with (M cycles it).
    pub method: LightingMethod,
    /// Show this glTF scene, with its own lights, instead of the generated arena.
    pub scene: Option<PathBuf>,
    /// A bake directory of the scene (`lamplight bake`): its lightmaps light the
    /// static instances.
    pub lightmaps: Option<PathBuf>,
    /// The exposure (`None`: the camera's, else auto, adapting as the view changes).
    pub exposure: Option<Exposure>,
    /// The tonemap to start with (T cycles it).
    pub tonemap: Tonemap,
    /// Leave a scene without lights unlit instead of using the default rig.
    pub no_default_lights: bool,
    /// Run the headless soak for this many seconds instead ([`crate::soak`]).
    pub soak: Option<f64>,
    /// Where the soak's per-second curve goes (CSV; a `.json` summary beside it).
    pub soak_out: PathBuf,
    /// An equirectangular HDR environment map (sky and image-based light), and its
    /// intensity multiplier.
    pub environment: Option<PathBuf>,
    pub environment_intensity: f32,
}

impl Default for DemoOptions {
    fn default() -> Self {
        DemoOptions {
            lights: 64,
            headless: false,
            out: PathBuf::from("out/demo.png"),
            size: (1280, 720),
            frames: 0,
            method: LightingMethod::Auto,
            scene: None,
            lightmaps: None,
            exposure: None,
            tonemap: Tonemap::DEFAULT,
            no_default_lights: false,
            soak: None,
            soak_out: PathBuf::from("out/soak.csv"),
            environment: None,
            environment_intensity: 1.0,
        }
    }
}

/// Why the demo stopped early.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    #[error(transparent)]
    Gpu(#[from] crate::render::GpuError),
    #[error("cannot write {path}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("window: {0}")]
    Window(String),
    #[error("cannot load scene {path}")]
    Scene {
        path: PathBuf,
        source: crate::scene::SceneError,
    },
    #[error(transparent)]
    Lightmaps(#[from] crate::bake::LightmapError),
    #[error(transparent)]
    Render(#[from] crate::render::RenderError),
    #[error("soak failed: {0}")]
    Soak(String),
    #[error(transparent)]
    Environment(#[from] crate::environment::EnvironmentError),
}

const HELP: &str = "WASD/QE move, drag with the left mouse button (or arrow keys) to look, Shift = fast, V = next debug view, M = next lighting method, T = next tonemap, G = next anti-aliasing, O = next SSAO mode (auto, off, ssao), C = levels of detail and occlusion culling on/off, Space = pause lights, Esc = quit";

/// Runs the demo until its window closes (or `frames` have been shown).
pub fn run(a: DemoOptions) -> Result<(), DemoError> {
    let mut scene = match &a.scene {
        Some(path) => crate::scene::load_gltf(path).map_err(|source| DemoError::Scene {
            path: path.clone(),
            source,
        })?,
        None => arena_scene(&ArenaLayout {
            lights: a.lights,
            seed: 1,
        }),
    };
    let lightmaps = match &a.lightmaps {
        Some(dir) => Some(crate::bake::load_frame_lightmaps(&scene, dir)?),
        None => None,
    };
    let default_lighting = !a.no_default_lights && scene.add_default_lights();
    if default_lighting {
        println!(
            "the scene has no lights: lit by the default rig (--no-default-lights to turn it off)"
        );
    }
    let environment = match &a.environment {
        Some(path) => {
            let env = crate::environment::Environment::load(path, a.environment_intensity)?;
            for w in env.warnings() {
                eprintln!("warning: {w}");
            }
            Some(env.shared())
        }
        None => None,
    };
    let scene = &DemoScene {
        scene,
        lightmaps,
        default_lighting,
        environment,
    };
    if let Some(seconds) = a.soak {
        return soak(&a, scene, seconds);
    }
    if a.headless {
        return headless(&a, scene, "--headless given");
    }
    let has_display =
        std::env::var_os("DISPLAY").is_some() || std::env::var_os("WAYLAND_DISPLAY").is_some();
    if !has_display {
        return headless(
            &a,
            scene,
            "no display found (DISPLAY and WAYLAND_DISPLAY unset)",
        );
    }
    let event_loop = match EventLoop::new() {
        Ok(l) => l,
        Err(e) => return headless(&a, scene, &format!("cannot open the display ({e})")),
    };
    event_loop.set_control_flow(ControlFlow::Poll);
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_with_display_handle_from_env(
        Box::new(event_loop.owned_display_handle()),
    ));
    let app = new_app(scene, (1, 1), &a);
    let mut demo = Demo::new(a, app, instance);
    event_loop
        .run_app(&mut demo)
        .map_err(|e| DemoError::Window(e.to_string()))?;
    demo.error.map_or(Ok(()), Err)
}

/// The scene the demo shows, and the lightmaps of its bake.
struct DemoScene {
    scene: Scene,
    lightmaps: Option<crate::bake::SceneLightmaps>,
    /// The scene had no lights and the default rig lights it.
    default_lighting: bool,
    environment: Option<std::sync::Arc<crate::environment::Environment>>,
}

/// The scene with moving lights (all but the baked ones), viewed with `method`.
fn new_app(s: &DemoScene, (w, h): (u32, u32), a: &DemoOptions) -> SceneApp {
    let mut app = SceneApp::new(&s.scene, w, h);
    app.set_lightmaps(s.lightmaps.as_ref());
    app.set_environment(s.environment.clone());
    app.animate_point_lights();
    let v = app.view_settings();
    app.set_view_settings(ViewSettings {
        lighting: a.method,
        exposure: s.scene.exposure_or(a.exposure),
        tonemap: a.tonemap,
        ambient: if s.default_lighting {
            crate::scene::DEFAULT_AMBIENT
        } else {
            v.ambient
        },
        // Levels of detail and occlusion culling, as `render` has them (key C).
        geometry: crate::frame::GeometrySettings::REDUCED,
        ..v
    });
    app
}

fn soak(a: &DemoOptions, scene: &DemoScene, seconds: f64) -> Result<(), DemoError> {
    let ctx = GpuContext::headless()?;
    let mut app = new_app(scene, a.size, a);
    app.set_output(RenderOutput::Headless(Box::new(HeadlessRenderer::new(
        &ctx,
    ))));
    let options = crate::soak::SoakOptions {
        duration: std::time::Duration::from_secs_f64(seconds.max(1.0)),
        csv: a.soak_out.clone(),
        max_rss_slope_mib_per_min: crate::soak::MAX_RSS_SLOPE_MIB_PER_MIN,
        max_gpu_slope_mib_per_min: crate::soak::MAX_GPU_SLOPE_MIB_PER_MIN,
        max_gpu_rise_mib: None,
    };
    let report = crate::soak::run(&mut app, &scene.scene, &options);
    let write = |path: PathBuf, bytes: &[u8]| {
        crate::io::write_atomic(&path, bytes).map_err(|source| DemoError::Write { path, source })
    };
    write(a.soak_out.clone(), crate::soak::csv(&report).as_bytes())?;
    write(
        a.soak_out.with_extension("json"),
        serde_json::to_string_pretty(&report)
            .unwrap_or_default()
            .as_bytes(),
    )?;
    let last = report.samples.last();
    println!(
        "soak: {} frames in {:.0} s on {}; {} entities spawned, {} despawned, {} resizes; \
         RSS {:.1} MiB at the end, {:+.2} MiB/min over the second half; GPU allocator {} MiB, \
         {:+.2} MiB/min; renderer pools {:+.2} MiB/min; curve in {}",
        report.frames,
        last.map_or(0.0, |s| s.t_s),
        ctx.adapter_name(),
        report.spawned,
        report.despawned,
        report.resizes,
        last.map_or(0.0, |s| s.rss_mib),
        report.rss_slope_mib_per_min,
        last.and_then(|s| s.gpu_allocated_mib)
            .map_or("n/a".into(), |g| format!("{g:.1}")),
        report.gpu_slope_mib_per_min,
        report.renderer_slope_mib_per_min,
        a.soak_out.display()
    );
    match report.failure {
        Some(why) => Err(DemoError::Soak(why)),
        None => Ok(()),
    }
}

fn headless(a: &DemoOptions, scene: &DemoScene, why: &str) -> Result<(), DemoError> {
    let ctx = GpuContext::headless()?;
    let mut app = new_app(scene, a.size, a);
    app.set_output(RenderOutput::Headless(Box::new(HeadlessRenderer::new(
        &ctx,
    ))));
    let frames = a.frames.max(1);
    for i in 0..frames {
        app.set_time(i as f32 / 30.0);
        app.update();
        if let Some(e) = app.last_frame().error.clone() {
            return Err(e.into());
        }
    }
    let image = match app.output_mut().as_deref() {
        Some(RenderOutput::Headless(r)) => r.read_image()?,
        _ => unreachable!("a headless output was installed above"),
    };
    crate::io::write_png(&a.out, &image).map_err(|source| DemoError::Write {
        path: a.out.clone(),
        source,
    })?;
    let ms = app.last_frame().stats.as_ref().map_or(0.0, |s| s.wall_ms);
    let what = match (&a.scene, &a.lightmaps) {
        (None, _) => format!("the arena demo ({} lights", a.lights),
        (Some(p), None) => format!(
            "{} ({} punctual lights",
            p.display(),
            scene.scene.lights.len()
        ),
        (Some(p), Some(d)) => format!(
            "{} with the lightmaps of {} ({} punctual lights",
            p.display(),
            d.display(),
            scene.scene.lights.len()
        ),
    };
    println!(
        "{why}: rendered {what}, {} frame(s), last {ms:.1} ms on {}) headless to {}",
        frames,
        ctx.adapter_name(),
        a.out.display()
    );
    Ok(())
}

/// Yaw/pitch fly camera.
struct FlyCamera {
    position: Vec3,
    yaw: f32,
    pitch: f32,
}

impl FlyCamera {
    fn from_transform(t: &Transform) -> FlyCamera {
        let (yaw, pitch, _) = t.rotation.to_euler(EulerRot::YXZ);
        FlyCamera {
            position: t.translation,
            yaw,
            pitch,
        }
    }

    fn rotation(&self) -> Quat {
        Quat::from_euler(EulerRot::YXZ, self.yaw, self.pitch, 0.0)
    }

    fn transform(&self) -> Transform {
        Transform::from_translation(self.position).with_rotation(self.rotation())
    }
}

struct Demo {
    args: DemoOptions,
    app: SceneApp,
    instance: wgpu::Instance,
    window: Option<Arc<Window>>,
    camera: Option<FlyCamera>,
    keys: HashSet<KeyCode>,
    dragging: bool,
    last_cursor: Option<(f64, f64)>,
    start: Instant,
    last_frame: Instant,
    animation_time: f32,
    paused: bool,
    frames: u64,
    fps_window: (Instant, u64),
    error: Option<DemoError>,
}

impl Demo {
    fn new(args: DemoOptions, app: SceneApp, instance: wgpu::Instance) -> Demo {
        let now = Instant::now();
        Demo {
            args,
            app,
            instance,
            window: None,
            camera: None,
            keys: HashSet::new(),
            dragging: false,
            last_cursor: None,
            start: now,
            last_frame: now,
            animation_time: 0.0,
            paused: false,
            frames: 0,
            fps_window: (now, 0),
            error: None,
        }
    }

    fn fail(&mut self, event_loop: &ActiveEventLoop, e: DemoError) {
        self.error = Some(e);
        event_loop.exit();
    }

    fn create_window(&mut self, event_loop: &ActiveEventLoop) -> Result<(), DemoError> {
        let attrs = Window::default_attributes()
            .with_title("lamplight — arena")
            .with_inner_size(winit::dpi::PhysicalSize::new(
                self.args.size.0,
                self.args.size.1,
            ));
        let window = Arc::new(
            event_loop
                .create_window(attrs)
                .map_err(|e| DemoError::Window(e.to_string()))?,
        );
        let surface = self
            .instance
            .create_surface(window.clone())
            .map_err(crate::render::GpuError::from)?;
        let ctx = pollster::block_on(GpuContext::with_instance(
            self.instance.clone(),
            Some(&surface),
        ))?;
        let size = window.inner_size();
        let output = SurfaceOutput::new(&ctx, surface, size.width, size.height)?;
        self.app.set_output(RenderOutput::Window(Box::new(output)));
        self.app.resize(size.width, size.height);
        self.camera = Some(FlyCamera::from_transform(&self.app.camera_transform()));
        println!(
            "lamplight demo on {}: {} moving lights. {HELP}",
            ctx.adapter_name(),
            self.args.lights
        );
        self.window = Some(window);
        Ok(())
    }

    fn step(&mut self) {
        let now = Instant::now();
        let dt = (now - self.last_frame).as_secs_f32().min(0.25);
        self.last_frame = now;
        if let Some(cam) = &mut self.camera {
            let fast =
                self.keys.contains(&KeyCode::ShiftLeft) || self.keys.contains(&KeyCode::ShiftRight);
            let speed = if fast { 30.0 } else { 8.0 } * dt;
            let rot = cam.rotation();
            let axis = |pos: KeyCode, neg: KeyCode| {
                (self.keys.contains(&pos) as i32 - self.keys.contains(&neg) as i32) as f32
            };
            let forward = rot * Vec3::NEG_Z;
            let right = rot * Vec3::X;
            cam.position += (forward * axis(KeyCode::KeyW, KeyCode::KeyS)
                + right * axis(KeyCode::KeyD, KeyCode::KeyA)
                + Vec3::Y * axis(KeyCode::KeyE, KeyCode::KeyQ))
                * speed;
            cam.yaw += axis(KeyCode::ArrowLeft, KeyCode::ArrowRight) * 1.5 * dt;
            cam.pitch = (cam.pitch + axis(KeyCode::ArrowUp, KeyCode::ArrowDown) * 1.5 * dt)
                .clamp(-1.55, 1.55);
            let t = cam.transform();
            if t != self.app.camera_transform() {
                self.app.set_camera_transform(t);
            }
        }
        if !self.paused {
            self.animation_time += dt;
            self.app.set_time(self.animation_time);
        }
        self.app.update();
        self.frames += 1;
        self.fps_window.1 += 1;
        let elapsed = self.fps_window.0.elapsed().as_secs_f32();
        if elapsed > 1.0 {
            if let Some(w) = &self.window {
                // GPU time of the passes (timed a frame or two late: the window keeps
                // frames in flight).
                let (ms, method) = self
                    .app
                    .last_frame()
                    .stats
                    .as_ref()
                    .map_or((0.0, "-"), |s| {
                        (s.passes.iter().filter_map(|p| p.ms).sum::<f64>(), s.method)
                    });
                w.set_title(&format!(
                    "lamplight — arena, {} lights — {method} — view `{}` — {:.1} fps ({ms:.1} ms GPU frame)",
                    self.args.lights,
                    self.app.debug_view().name(),
                    self.fps_window.1 as f32 / elapsed
                ));
            }
            self.fps_window = (Instant::now(), 0);
        }
    }
}

impl ApplicationHandler for Demo {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.window.is_none() {
            if let Err(e) = self.create_window(event_loop) {
                self.fail(event_loop, e);
            }
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(size) => self.app.resize(size.width, size.height),
            WindowEvent::KeyboardInput { event, .. } => {
                let PhysicalKey::Code(code) = event.physical_key else {
                    return;
                };
                if event.state == ElementState::Pressed {
                    if !event.repeat {
                        match code {
                            KeyCode::Escape => event_loop.exit(),
                            KeyCode::KeyV => {
                                let next = self.app.debug_view().next();
                                self.app.set_debug_view(next);
                                println!("view: {}", next.name());
                            }
                            KeyCode::KeyM => {
                                let settings = self.app.view_settings();
                                let lighting = settings.lighting.next();
                                self.app.set_view_settings(crate::frame::ViewSettings {
                                    lighting,
                                    ..settings
                                });
                                println!("lighting method: {}", lighting.name());
                            }
                            KeyCode::KeyT => {
                                let settings = self.app.view_settings();
                                let i =
                                    (settings.tonemap.index() as usize + 1) % Tonemap::ALL.len();
                                let tonemap = Tonemap::ALL[i];
                                self.app.set_view_settings(crate::frame::ViewSettings {
                                    tonemap,
                                    ..settings
                                });
                                println!("tonemap: {}", tonemap.name());
                            }
                            KeyCode::KeyG => {
                                let settings = self.app.view_settings();
                                let all = crate::frame::AntiAliasing::ALL;
                                let i = all.iter().position(|a| *a == settings.anti_aliasing);
                                let anti_aliasing = all[(i.unwrap_or(0) + 1) % all.len()];
                                self.app.set_view_settings(crate::frame::ViewSettings {
                                    anti_aliasing,
                                    ..settings
                                });
                                println!("anti-aliasing: {}", anti_aliasing.name());
                            }
                            KeyCode::KeyO => {
                                let settings = self.app.view_settings();
                                let mut ao = settings.ambient_occlusion;
                                let all = crate::frame::AoMode::ALL;
                                let i = all.iter().position(|m| *m == ao.mode);
                                ao.mode = all[(i.unwrap_or(0) + 1) % all.len()];
                                self.app.set_view_settings(crate::frame::ViewSettings {
                                    ambient_occlusion: ao,
                                    ..settings
                                });
                                println!("ambient occlusion: {}", ao.mode.name());
                            }
                            KeyCode::KeyC => {
                                let settings = self.app.view_settings();
                                let reduced = settings.geometry.occlusion;
                                let geometry = if reduced {
                                    crate::frame::GeometrySettings::FULL
                                } else {
                                    crate::frame::GeometrySettings::REDUCED
                                };
                                self.app.set_view_settings(crate::frame::ViewSettings {
                                    geometry,
                                    ..settings
                                });
                                println!(
                                    "levels of detail and occlusion culling: {}",
                                    if reduced { "off" } else { "on" }
                                );
                            }
                            KeyCode::Space => self.paused = !self.paused,
                            _ => {}
                        }
                    }
                    self.keys.insert(code);
                } else {
                    self.keys.remove(&code);
                }
            }
            WindowEvent::MouseInput {
                state,
                button: MouseButton::Left,
                ..
            } => {
                self.dragging = state == ElementState::Pressed;
                self.last_cursor = None;
            }
            WindowEvent::CursorMoved { position, .. } => {
                if self.dragging {
                    if let (Some((x, y)), Some(cam)) = (self.last_cursor, self.camera.as_mut()) {
                        cam.yaw -= (position.x - x) as f32 * 0.004;
                        cam.pitch =
                            (cam.pitch - (position.y - y) as f32 * 0.004).clamp(-1.55, 1.55);
                    }
                    self.last_cursor = Some((position.x, position.y));
                }
            }
            WindowEvent::RedrawRequested => {
                self.step();
                if let Some(e) = self.app.last_frame().error.clone() {
                    // A lost device or a rejected frame ends the demo with the reason.
                    self.error = Some(e.into());
                    event_loop.exit();
                } else if self.args.frames > 0 && self.frames >= self.args.frames {
                    event_loop.exit();
                }
            }
            _ => {}
        }
    }

    fn about_to_wait(&mut self, _event_loop: &ActiveEventLoop) {
        if let Some(w) = &self.window {
            w.request_redraw();
        }
    }

    fn exiting(&mut self, _event_loop: &ActiveEventLoop) {
        let secs = self.start.elapsed().as_secs_f32();
        println!("{} frames in {secs:.1} s", self.frames);
    }
}
