//! `bevy_app` integration (feature `bevy_app`, on by default): [`LamplightPlugin`] as a
//! [`Plugin`], and [`LamplightWindowPlugin`], a runner that owns the window (winit), the
//! GPU and the frame loop, or renders headless to a PNG and a stats JSON.

use super::components::{ExtractedFrame, RenderSize};
use super::plugin::LamplightPlugin;
use super::render::{FrameRendered, LastFrameStats, RenderOutput};
use crate::render::surface::SurfaceOutput;
use crate::render::{FrameStats, GpuContext, HeadlessRenderer};
use bevy_app::{App, AppExit, Plugin, PluginsState, PostUpdate};
use bevy_ecs::prelude::*;
use bevy_ecs::schedule::{InternedScheduleLabel, ScheduleLabel};
use glam::Vec2;
use std::collections::HashSet;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;
use winit::application::ApplicationHandler;
use winit::event::{DeviceEvent, DeviceId, ElementState, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::PhysicalKey;
use winit::window::{CursorGrabMode, Window, WindowId};

pub use winit::event::MouseButton;
pub use winit::keyboard::KeyCode;

/// Adds the lamplight resources and systems (in their [`LamplightSet`](super::LamplightSet)s)
/// to [`PostUpdate`]; see [`LamplightPlugin::in_schedule`] for another schedule. The App
/// clears the change trackers after each update, as the systems need.
impl Plugin for LamplightPlugin {
    fn build(&self, app: &mut App) {
        build(app, PostUpdate.intern());
    }
}

impl LamplightPlugin {
    /// The plugin with its systems in `schedule` instead of [`PostUpdate`] (a schedule
    /// that does not exist yet is created; run it once per frame).
    pub fn in_schedule(schedule: impl ScheduleLabel) -> LamplightPluginIn {
        LamplightPluginIn {
            schedule: schedule.intern(),
        }
    }
}

/// [`LamplightPlugin`] in a schedule the game names ([`LamplightPlugin::in_schedule`]).
#[derive(Clone, Copy, Debug)]
pub struct LamplightPluginIn {
    pub schedule: InternedScheduleLabel,
}

impl Plugin for LamplightPluginIn {
    fn build(&self, app: &mut App) {
        build(app, self.schedule);
    }

    /// Only one lamplight plugin per App: a second would add every system twice.
    fn name(&self) -> &str {
        std::any::type_name::<LamplightPlugin>()
    }
}

fn build(app: &mut App, schedule: InternedScheduleLabel) {
    LamplightPlugin.init_resources(app.world_mut());
    app.add_message::<FrameRendered>();
    app.edit_schedule(schedule, |s| LamplightPlugin.configure(s));
}

/// Time as the runner advances it, once per frame before the update.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameTime {
    /// Seconds since the previous frame, at most 0.25 so a stall does not throw things
    /// across the world (the fixed step when headless).
    pub delta: f32,
    /// Seconds since the previous frame, not capped: for frame-time displays (headless:
    /// how long the previous frame's update took).
    pub real_delta: f32,
    /// Seconds since the first frame.
    pub elapsed: f32,
    /// Frames started so far, this one included.
    pub frame: u64,
}

/// Keyboard and mouse as the window saw them since the previous frame.
#[derive(Resource, Clone, Debug, Default)]
pub struct Input {
    pub keys: HashSet<KeyCode>,
    pub keys_pressed: HashSet<KeyCode>,
    pub buttons: HashSet<MouseButton>,
    pub buttons_pressed: HashSet<MouseButton>,
    /// Raw mouse motion since the previous frame, in device units.
    pub mouse_delta: Vec2,
    /// Whether the cursor is captured for mouse look (a click captures it, Esc frees it).
    pub cursor_captured: bool,
}

impl Input {
    pub fn pressed(&self, key: KeyCode) -> bool {
        self.keys.contains(&key)
    }

    /// Pressed during the last frame (not a key repeat).
    pub fn just_pressed(&self, key: KeyCode) -> bool {
        self.keys_pressed.contains(&key)
    }

    pub fn button(&self, b: MouseButton) -> bool {
        self.buttons.contains(&b)
    }

    pub fn button_just_pressed(&self, b: MouseButton) -> bool {
        self.buttons_pressed.contains(&b)
    }

    fn end_frame(&mut self) {
        self.keys_pressed.clear();
        self.buttons_pressed.clear();
        self.mouse_delta = Vec2::ZERO;
    }
}

/// How the runner drives the App.
#[derive(Resource, Clone, Debug, PartialEq)]
pub enum RunMode {
    Window,
    /// Rendering without a window (asked for, or no display), `frames` frames.
    Headless(HeadlessRun),
}

/// A headless run: `frames` frames at a fixed step, then the last one to a PNG and the
/// per-frame stats to a JSON file.
#[derive(Clone, Debug, PartialEq)]
pub struct HeadlessRun {
    pub frames: u64,
    pub png: PathBuf,
    pub stats: PathBuf,
    /// Seconds per frame ([`FrameTime::delta`]).
    pub step: f32,
}

impl Default for HeadlessRun {
    fn default() -> Self {
        HeadlessRun {
            frames: 1,
            png: PathBuf::from("out/game.png"),
            stats: PathBuf::from("out/game.json"),
            step: 1.0 / 30.0,
        }
    }
}

/// Runs the App in a window lamplight opens (winit, the GPU, the surface, the frame
/// loop, [`FrameTime`], [`Input`], resizes), or headless ([`HeadlessRun`]) when asked
/// or when there is no display. A game adds it after [`LamplightPlugin`] and writes no
/// window or renderer code. Esc frees a captured cursor, then quits; closing the window
/// quits; so does an [`AppExit`] message.
#[derive(Clone, Debug)]
pub struct LamplightWindowPlugin {
    pub title: String,
    pub size: (u32, u32),
    /// `Some`: render headless even with a display.
    pub headless: Option<HeadlessRun>,
    /// Quit after this many frames in a window (0: run until closed).
    pub frames: u64,
}

impl Default for LamplightWindowPlugin {
    fn default() -> Self {
        LamplightWindowPlugin {
            title: "lamplight".into(),
            size: (1280, 720),
            headless: None,
            frames: 0,
        }
    }
}

/// What [`LamplightWindowPlugin::parse_args`] did not accept.
#[derive(Debug, thiserror::Error)]
pub enum ArgsError {
    #[error("`{0}` needs a value")]
    Missing(String),
    #[error("`{flag}`: `{value}` is not {what}")]
    Invalid {
        flag: String,
        value: String,
        what: &'static str,
    },
    #[error("unknown argument `{0}` (known: --headless, --frames N, --out FILE.png, --size WxH)")]
    Unknown(String),
}

impl LamplightWindowPlugin {
    pub fn new(title: impl Into<String>) -> Self {
        LamplightWindowPlugin {
            title: title.into(),
            ..Default::default()
        }
    }

    /// Applies `--headless`, `--frames N`, `--out FILE.png` (the stats go beside it as
    /// `.json`) and `--size WxH` from `args` (without the program name).
    pub fn parse_args<I: IntoIterator<Item = String>>(
        mut self,
        args: I,
    ) -> Result<Self, ArgsError> {
        let mut headless = false;
        let mut frames = None;
        let mut out = None;
        let mut it = args.into_iter();
        while let Some(a) = it.next() {
            let mut value = |flag: &str| it.next().ok_or_else(|| ArgsError::Missing(flag.into()));
            match a.as_str() {
                "--headless" => headless = true,
                "--frames" => {
                    let v = value("--frames")?;
                    frames = Some(v.parse::<u64>().map_err(|_| ArgsError::Invalid {
                        flag: a.clone(),
                        value: v,
                        what: "a frame count",
                    })?);
                }
                "--out" => out = Some(PathBuf::from(value("--out")?)),
                "--size" => {
                    let v = value("--size")?;
                    let size = v
                        .split_once('x')
                        .and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)))
                        .filter(|&(w, h): &(u32, u32)| w > 0 && h > 0 && w <= 8192 && h <= 8192);
                    self.size = size.ok_or(ArgsError::Invalid {
                        flag: a.clone(),
                        value: v,
                        what: "a size WxH (1..=8192 each)",
                    })?;
                }
                _ => return Err(ArgsError::Unknown(a)),
            }
        }
        if headless || out.is_some() {
            let mut run = self.headless.take().unwrap_or_default();
            if let Some(f) = frames {
                run.frames = f.max(1);
            }
            if let Some(png) = out {
                run.stats = png.with_extension("json");
                run.png = png;
            }
            self.headless = Some(run);
        } else if let Some(f) = frames {
            self.frames = f;
        }
        Ok(self)
    }
}

impl Plugin for LamplightWindowPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<FrameTime>();
        app.init_resource::<Input>();
        let has_display =
            std::env::var_os("DISPLAY").is_some() || std::env::var_os("WAYLAND_DISPLAY").is_some();
        let mode = match (&self.headless, has_display) {
            (Some(run), _) => RunMode::Headless(run.clone()),
            (None, false) => {
                eprintln!(
                    "no display found (DISPLAY and WAYLAND_DISPLAY unset): rendering headless"
                );
                RunMode::Headless(HeadlessRun::default())
            }
            (None, true) => RunMode::Window,
        };
        app.world_mut().insert_resource(RenderSize {
            width: self.size.0,
            height: self.size.1,
        });
        app.insert_resource(mode.clone());
        let this = self.clone();
        app.set_runner(move |app| match mode {
            RunMode::Headless(run) => run_headless(app, run),
            RunMode::Window => run_window(app, this),
        });
    }
}

fn finish_plugins(app: &mut App) {
    while app.plugins_state() == PluginsState::Adding {
        std::thread::yield_now();
    }
    app.finish();
    app.cleanup();
}

fn fail(what: &str, e: impl std::fmt::Display) -> AppExit {
    eprintln!("{what}: {e}");
    AppExit::error()
}

/// One frame's figures in the headless stats file.
#[derive(serde::Serialize)]
struct FrameRecord {
    frame: u64,
    /// CPU time of the whole update (systems, extraction, render, GPU wait).
    update_ms: f64,
    lights: usize,
    /// Lights whose position differs from the previous frame's, slot by slot.
    lights_moved: usize,
    stats: Option<FrameStats>,
}

#[derive(serde::Serialize)]
struct HeadlessReport<'a> {
    adapter: String,
    width: u32,
    height: u32,
    frames: Vec<FrameRecord>,
    png: &'a std::path::Path,
}

/// Renders `run.frames` frames headless, writes the last one and the stats, and exits
/// with an error code if anything failed.
pub fn run_headless(mut app: App, run: HeadlessRun) -> AppExit {
    finish_plugins(&mut app);
    let ctx = match GpuContext::headless() {
        Ok(c) => c,
        Err(e) => return fail("no GPU for the headless run", e),
    };
    app.world_mut()
        .insert_resource(RenderOutput::Headless(Box::new(HeadlessRenderer::new(
            &ctx,
        ))));
    let size = *app.world().resource::<RenderSize>();
    let mut records = Vec::new();
    let mut previous: Vec<glam::Vec3> = Vec::new();
    let mut last_ms = 0.0;
    for frame in 1..=run.frames.max(1) {
        {
            let mut t = app.world_mut().resource_mut::<FrameTime>();
            t.delta = run.step;
            // What the previous frame took here (there is no display to pace it).
            t.real_delta = last_ms as f32 / 1e3;
            t.elapsed = (frame - 1) as f32 * run.step;
            t.frame = frame;
        }
        let started = Instant::now();
        app.update();
        let update_ms = started.elapsed().as_secs_f64() * 1e3;
        last_ms = update_ms;
        if let Some(e) = app.world().resource::<LastFrameStats>().error.clone() {
            return fail("frame failed", e);
        }
        let positions: Vec<glam::Vec3> = app
            .world()
            .resource::<ExtractedFrame>()
            .0
            .as_ref()
            .map(|f| f.lights.iter().map(|l| l.position).collect())
            .unwrap_or_default();
        let moved = positions
            .iter()
            .zip(&previous)
            .filter(|(a, b)| a != b)
            .count();
        records.push(FrameRecord {
            frame,
            update_ms,
            lights: positions.len(),
            lights_moved: moved,
            stats: app.world().resource::<LastFrameStats>().stats.clone(),
        });
        previous = positions;
        if let Some(exit) = app.should_exit() {
            return exit;
        }
    }
    let image = match app.world().get_resource::<RenderOutput>() {
        Some(RenderOutput::Headless(r)) => match r.read_image() {
            Ok(i) => i,
            Err(e) => return fail("cannot read the frame back", e),
        },
        _ => return fail("headless run", "the render output was removed"),
    };
    if let Err(e) = crate::io::write_png(&run.png, &image) {
        return fail(&format!("cannot write {}", run.png.display()), e);
    }
    let report = HeadlessReport {
        adapter: ctx.adapter_name().to_string(),
        width: size.width,
        height: size.height,
        frames: records,
        png: &run.png,
    };
    let json = match serde_json::to_vec_pretty(&report) {
        Ok(j) => j,
        Err(e) => return fail("stats", e),
    };
    if let Err(e) = crate::io::write_atomic(&run.stats, &json) {
        return fail(&format!("cannot write {}", run.stats.display()), e);
    }
    println!(
        "headless: {} frame(s) at {}x{} on {} -> {} and {}",
        run.frames.max(1),
        size.width,
        size.height,
        ctx.adapter_name(),
        run.png.display(),
        run.stats.display()
    );
    AppExit::Success
}

/// Opens the window and runs the App in winit's event loop until it exits.
pub fn run_window(mut app: App, plugin: LamplightWindowPlugin) -> AppExit {
    finish_plugins(&mut app);
    let event_loop = match EventLoop::new() {
        Ok(l) => l,
        Err(e) => return fail("cannot open the display", e),
    };
    event_loop.set_control_flow(ControlFlow::Poll);
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_with_display_handle_from_env(
        Box::new(event_loop.owned_display_handle()),
    ));
    let now = Instant::now();
    let mut runner = WindowRunner {
        app,
        plugin,
        instance,
        window: None,
        start: now,
        last: now,
        frames: 0,
        exit: None,
    };
    if let Err(e) = event_loop.run_app(&mut runner) {
        return fail("window", e);
    }
    runner.exit.unwrap_or(AppExit::Success)
}

struct WindowRunner {
    app: App,
    plugin: LamplightWindowPlugin,
    instance: wgpu::Instance,
    window: Option<Arc<Window>>,
    start: Instant,
    last: Instant,
    frames: u64,
    exit: Option<AppExit>,
}

impl WindowRunner {
    fn quit(&mut self, event_loop: &ActiveEventLoop, exit: AppExit) {
        self.exit.get_or_insert(exit);
        event_loop.exit();
    }

    fn open(&mut self, event_loop: &ActiveEventLoop) -> Result<(), String> {
        let attrs = Window::default_attributes()
            .with_title(self.plugin.title.clone())
            .with_inner_size(winit::dpi::PhysicalSize::new(
                self.plugin.size.0,
                self.plugin.size.1,
            ));
        let window = Arc::new(event_loop.create_window(attrs).map_err(|e| e.to_string())?);
        let surface = self
            .instance
            .create_surface(window.clone())
            .map_err(|e| e.to_string())?;
        let ctx = pollster::block_on(GpuContext::with_instance(
            self.instance.clone(),
            Some(&surface),
        ))
        .map_err(|e| e.to_string())?;
        let size = window.inner_size();
        let output = SurfaceOutput::new(&ctx, surface, size.width, size.height)
            .map_err(|e| e.to_string())?;
        let world = self.app.world_mut();
        world.insert_resource(RenderOutput::Window(Box::new(output)));
        world.insert_resource(RenderSize {
            width: size.width,
            height: size.height,
        });
        println!("{} on {}", self.plugin.title, ctx.adapter_name());
        self.window = Some(window);
        Ok(())
    }

    fn resize(&mut self, width: u32, height: u32) {
        let world = self.app.world_mut();
        world.insert_resource(RenderSize { width, height });
        if let Some(mut out) = world.get_resource_mut::<RenderOutput>()
            && let RenderOutput::Window(s) = out.as_mut()
        {
            s.resize(width, height);
        }
    }

    fn capture(&mut self, on: bool) {
        let Some(w) = &self.window else { return };
        let ok = if on {
            w.set_cursor_grab(CursorGrabMode::Locked)
                .or_else(|_| w.set_cursor_grab(CursorGrabMode::Confined))
                .is_ok()
        } else {
            w.set_cursor_grab(CursorGrabMode::None).is_ok()
        };
        w.set_cursor_visible(!(on && ok));
        self.app.world_mut().resource_mut::<Input>().cursor_captured = on && ok;
    }

    fn step(&mut self, event_loop: &ActiveEventLoop) {
        let now = Instant::now();
        {
            let mut t = self.app.world_mut().resource_mut::<FrameTime>();
            t.real_delta = (now - self.last).as_secs_f32();
            t.delta = t.real_delta.min(0.25);
            t.elapsed = (now - self.start).as_secs_f32();
            t.frame += 1;
        }
        self.last = now;
        self.app.update();
        self.app.world_mut().resource_mut::<Input>().end_frame();
        self.frames += 1;
        if let Some(e) = self.app.world().resource::<LastFrameStats>().error.clone() {
            self.quit(event_loop, fail("frame failed", e));
        } else if let Some(exit) = self.app.should_exit() {
            self.quit(event_loop, exit);
        } else if self.plugin.frames > 0 && self.frames >= self.plugin.frames {
            self.quit(event_loop, AppExit::Success);
        }
    }
}

impl ApplicationHandler for WindowRunner {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.window.is_none()
            && let Err(e) = self.open(event_loop)
        {
            self.quit(event_loop, fail("cannot open the window", e));
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        match event {
            WindowEvent::CloseRequested => self.quit(event_loop, AppExit::Success),
            WindowEvent::Resized(size) => self.resize(size.width, size.height),
            WindowEvent::Focused(false) => self.capture(false),
            WindowEvent::KeyboardInput { event, .. } => {
                let PhysicalKey::Code(code) = event.physical_key else {
                    return;
                };
                let (escape, captured) = {
                    let mut input = self.app.world_mut().resource_mut::<Input>();
                    if event.state == ElementState::Pressed {
                        if !event.repeat {
                            input.keys_pressed.insert(code);
                        }
                        input.keys.insert(code);
                    } else {
                        input.keys.remove(&code);
                    }
                    let escape = code == KeyCode::Escape
                        && event.state == ElementState::Pressed
                        && !event.repeat;
                    (escape, input.cursor_captured)
                };
                if escape && captured {
                    self.capture(false);
                } else if escape {
                    self.quit(event_loop, AppExit::Success);
                }
            }
            WindowEvent::MouseInput { state, button, .. } => {
                let captured = {
                    let mut input = self.app.world_mut().resource_mut::<Input>();
                    if state == ElementState::Pressed {
                        input.buttons.insert(button);
                        input.buttons_pressed.insert(button);
                    } else {
                        input.buttons.remove(&button);
                    }
                    input.cursor_captured
                };
                if state == ElementState::Pressed && !captured {
                    self.capture(true);
                }
            }
            WindowEvent::RedrawRequested => self.step(event_loop),
            _ => {}
        }
    }

    fn device_event(&mut self, _: &ActiveEventLoop, _: DeviceId, event: DeviceEvent) {
        if let DeviceEvent::MouseMotion { delta } = event {
            let mut input = self.app.world_mut().resource_mut::<Input>();
            if input.cursor_captured {
                input.mouse_delta += Vec2::new(delta.0 as f32, delta.1 as f32);
            }
        }
    }

    fn about_to_wait(&mut self, _: &ActiveEventLoop) {
        if let Some(w) = &self.window {
            w.request_redraw();
        }
    }
}
