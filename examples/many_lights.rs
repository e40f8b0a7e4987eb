//! Thousands of moving point lights over the arena, in a window (headless without a
//! display). M cycles the lighting method, V the debug views (the light heat map is
//! one of them); the window title shows the method and the frame time.
//!
//! `cargo run --release --example many_lights [-- LIGHTS [METHOD]]`, e.g. `-- 4096 deferred-tiled`.

use lamplight::demo::{DemoOptions, run};
use lamplight::frame::LightingMethod;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let lights = match args.next() {
        Some(n) => n
            .parse()
            .map_err(|_| format!("`{n}` is not a light count"))?,
        None => 2048,
    };
    let method = match args.next() {
        Some(m) => LightingMethod::parse(&m).ok_or_else(|| {
            format!(
                "unknown lighting method `{m}`; one of: {}",
                LightingMethod::ALL.map(|v| v.name()).join(", ")
            )
        })?,
        None => LightingMethod::Auto,
    };
    run(DemoOptions {
        lights,
        method,
        out: "out/many_lights.png".into(),
        ..Default::default()
    })?;
    Ok(())
}
