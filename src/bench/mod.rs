//! The bench harness: every renderer configuration timed and measured against a ground-truth
//! reference, so each approximation has a cost and an error.
//!
//! A [`BenchSpec`] (TOML; its format is documented in [`spec`], with a worked example in
//! `assets/bench/core.toml`) names scenes, a size, frame counts, the reference renderer's
//! settings and the configurations. [`run`] renders each scene's reference once (cached on disk
//! under the output folder, keyed by [`reference_key`]), then times every configuration,
//! a scene's configurations one frame each in turn so that a shared machine's drift slows
//! them alike, and compares each with the reference. It writes, atomically:
//!
//! - `results.csv`: one row per (scene, config): times, per-pass GPU times, ꟻLIP mean / p50 /
//!   p95 / max, PSNR, relMSE, Pareto flag;
//! - `results.md`: the same as a markdown table with the conditions above it;
//! - `plot.png`: frame time against ꟻLIP mean, Pareto front per scene;
//! - `scaling.png` (when the scenes differ in light count): frame time and light
//!   evaluations against the number of lights, a line per config;
//! - `images/SCENE--CONFIG.png` (what the config rendered) and
//!   `heatmaps/SCENE--CONFIG.flip.png` (its ꟻLIP error map);
//! - `reference/SCENE-WxH-KEY.exr`: the cached references.
//!
//! The reference renderer is passed in as a [`ReferenceFn`], so the harness does not depend on
//! how ground truth is made; a scene's `reference_image` replaces it with an image file.

mod knobs;
mod plot;
mod report;
mod run;
pub mod spec;

pub use knobs::RenderKnobs;
pub use plot::{FAMILY as PLOT_FONT_FAMILY, register_font as register_plot_font};
pub use report::{BenchReport, BenchRow, PassTime, mark_pareto};
pub use run::{BenchError, ReferenceFn, reference_key, run};
pub use spec::{BenchSpec, ConfigSpec, MIN_FRAMES, SceneSpec};
