//! Light-list lighting, tiled and clustered: a compute pass culls lights into
//! per-tile or per-cluster lists, then a full-screen pass shades each pixel from its
//! list. The lists are sized by demand each frame: the culling counts every list's
//! entries, a one-workgroup scan gives each list its offset in a shared pool, and the
//! culling runs again to fill them (`shaders/common/packed_lists.wgsl`). Only a list
//! the pool cannot hold, or one that would hold a light index above 65,535 (entries are
//! 16-bit), makes its pixels loop over every light; the pool grows to what the frame
//! measured (read back a frame or two later), so that lasts a frame or two.
//!
//! Tiles are 16×16 pixels with the tile's depth bounds; clusters are 16×16-pixel tiles
//! × 4 exponential depth slices of each tile's own depth range (its nearest to its
//! farthest pixel, found by a first dispatch), assigned light-by-light.

use super::shadow_stencil::TileStencil;
use super::{
    ShadePipelines, Variants, compute_pipeline, deferred_bindings, deferred_entries, storage_entry,
    storage_rw_entry, texture_entry,
};
use crate::frame::LightingMethod;
use crate::frame::{FrameData, LightType};
use crate::render::graph::PassDecl;
use crate::render::graph::pass::{FramePlan, Pass, PassContext};
use crate::render::shader_lib::ShaderVariant;
use crate::render::stats::{FrameStats, LightListStats};

pub const TILE: u32 = 16;
/// Entries per tile in the list pool before any frame was measured (the pool then
/// grows to what frames need).
pub const TILE_POOL_START: u32 = 1024;
pub const CLUSTER_TILE: u32 = 16;
pub const CLUSTER_SLICES: u32 = 4;
/// Entries per cluster in the list pool before any frame was measured.
pub const CLUSTER_POOL_START: u32 = 256;
/// Loop iterations lavapipe allows one shader invocation, all loops together: on a CPU
/// adapter, frames with more clusters than this use tiled culling instead.
pub const CPU_LOOP_LIMIT: u32 = 65_535;

/// Why a frame with shadow maps runs its light-list shading's SHADOWS variant on every
/// tile, or None when it runs it only on the tiles the culling flags as reached by a
/// shadow-mapped light (`light_shadows` per light as `ShadowPlan` has it: [first map,
/// map count, ..]).
pub fn shadow_tiles_skip(frame: &FrameData, light_shadows: &[[u32; 8]]) -> Option<String> {
    frame
        .lights
        .iter()
        .zip(light_shadows)
        .any(|(l, e)| e[1] > 0 && l.ty == LightType::Directional)
        .then(|| "a directional light casts shadows and reaches every tile".into())
}

/// Cluster tiles (16×16 pixels) covering a `width` × `height` target.
fn cluster_tiles(width: u32, height: u32) -> u32 {
    width.div_ceil(CLUSTER_TILE) * height.div_ceil(CLUSTER_TILE)
}

/// Which list structure a [`LightListPass`] builds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Grid {
    Tiles,
    Clusters,
}

impl Grid {
    /// The culling shader's flags: `cones`, clusters also test spot lights' cones
    /// (frames with spot lights); `shadow_tiles`, flag the tiles shadow-mapped lights
    /// reach (frames split by the shadow stencil).
    /// `count`: the counting dispatch (LIST_COUNT), else the filling one.
    fn cull_flags(self, cones: bool, shadow_tiles: bool, count: bool) -> &'static [&'static str] {
        const SETS: [&[&str]; 8] = [
            &[],
            &["SPOT_CONES"],
            &["SHADOW_TILES"],
            &["SPOT_CONES", "SHADOW_TILES"],
            &["LIST_COUNT"],
            &["SPOT_CONES", "LIST_COUNT"],
            &["SHADOW_TILES", "LIST_COUNT"],
            &["SPOT_CONES", "SHADOW_TILES", "LIST_COUNT"],
        ];
        let cones = self == Grid::Clusters && cones;
        SETS[cones as usize | (shadow_tiles as usize) << 1 | (count as usize) << 2]
    }

    fn cull_path(self) -> &'static str {
        match self {
            Grid::Tiles => "lighting/tiled.wgsl",
            Grid::Clusters => "lighting/cluster_assign.wgsl",
        }
    }

    /// The culling and shading passes' names in the frame stats.
    pub fn names(self) -> [&'static str; 2] {
        match self {
            Grid::Tiles => ["tile_cull", "tiled_lighting"],
            Grid::Clusters => ["cluster_assign", "clustered_lighting"],
        }
    }

    pub fn shade_path(self) -> &'static str {
        match self {
            Grid::Tiles => "lighting/tiled_shade.wgsl",
            Grid::Clusters => "lighting/clustered.wgsl",
        }
    }

    /// (number of lists, pool entries per list before any frame was measured) at this
    /// output size.
    pub fn lists(self, width: u32, height: u32) -> (u32, u32) {
        match self {
            Grid::Tiles => (
                width.div_ceil(TILE) * height.div_ceil(TILE),
                TILE_POOL_START,
            ),
            Grid::Clusters => (
                cluster_tiles(width, height) * CLUSTER_SLICES,
                CLUSTER_POOL_START,
            ),
        }
    }

    /// `tiles` or `clusters`, for the stats.
    pub fn noun(self) -> &'static str {
        match self {
            Grid::Tiles => "tiles",
            Grid::Clusters => "clusters",
        }
    }

    fn dispatch(self, width: u32, height: u32, lights: u32) -> (u32, u32) {
        match self {
            Grid::Tiles => (width.div_ceil(TILE), height.div_ceil(TILE)),
            Grid::Clusters => (lights.div_ceil(64).max(1), 1),
        }
    }
}

/// What a frame's light lists needed, as the scan measured it (`list_offsets.wgsl`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct Measured {
    /// Pool entries the lists needed, each rounded up to even.
    entries: u32,
    overflowing: u32,
    longest: u32,
    /// Pool entries there were.
    capacity: u32,
}

/// The scan's measurements on their way back to the CPU: copied into `buffer` in a
/// frame, mapped after that frame's submission, read once mapped.
#[derive(Debug)]
struct Readback {
    buffer: wgpu::Buffer,
    /// 0 idle, 1 copy recorded, 2 mapping, 3 mapped, 4 map failed.
    state: std::sync::Arc<std::sync::atomic::AtomicU8>,
    /// The frame (this pass's count) whose measurements the copy holds.
    frame: u64,
}

const IDLE: u8 = 0;
const COPIED: u8 = 1;
const MAPPING: u8 = 2;
const MAPPED: u8 = 3;
const FAILED: u8 = 4;

impl Readback {
    fn state(&self) -> u8 {
        self.state.load(std::sync::atomic::Ordering::Acquire)
    }

    fn set(&self, s: u8) {
        self.state.store(s, std::sync::atomic::Ordering::Release);
    }

    /// Starts mapping a recorded copy (its frame has been submitted).
    fn map(&self) {
        if self.state() != COPIED {
            return;
        }
        self.set(MAPPING);
        let state = self.state.clone();
        self.buffer
            .slice(..)
            .map_async(wgpu::MapMode::Read, move |r| {
                state.store(
                    if r.is_ok() { MAPPED } else { FAILED },
                    std::sync::atomic::Ordering::Release,
                );
            });
    }

    /// The measurements once mapped (and the buffer unmapped, ready for the next copy).
    fn take(&self) -> Option<Measured> {
        match self.state() {
            MAPPED => {
                let m = {
                    let data = self.buffer.slice(..).get_mapped_range().ok()?;
                    let w: &[u32] = bytemuck::cast_slice(&data);
                    Measured {
                        entries: w[0],
                        overflowing: w[1],
                        longest: w[2],
                        capacity: w[3],
                    }
                };
                self.buffer.unmap();
                self.set(IDLE);
                Some(m)
            }
            FAILED => {
                self.set(IDLE);
                None
            }
            _ => None,
        }
    }
}

#[derive(Debug)]
struct ListBuffers {
    /// Per list: (count, first entry in the pool); the culling's counts in between.
    heads: wgpu::Buffer,
    /// The pool of 16-bit entries, two to a word.
    pool: wgpu::Buffer,
    /// What the scan measured: [entries needed, overflowing lists, longest, capacity].
    measured: wgpu::Buffer,
    /// Per tile: (nearest, farthest) view distance of its geometry (clusters only).
    tile_bounds: wgpu::Buffer,
    /// Per 16×16 tile: 1 when a shadow-mapped light is listed there (split frames).
    tile_shadowed: wgpu::Buffer,
}

/// One view's lists: its buffers and bind groups, for the scene bindings and pool size
/// they were built for, and its measurements' readback.
#[derive(Debug)]
struct ViewLists {
    targets: u64,
    bindings: u64,
    pool_entries: u64,
    buffers: ListBuffers,
    groups: [wgpu::BindGroup; 3],
    readback: Readback,
    /// The latest measurements read back, and the frame they are of.
    last: Option<(u64, Measured)>,
    /// Pool entries the measurements ask for (0: as built).
    wanted: u64,
    /// This view's frames so far.
    frame: u64,
}

#[derive(Debug)]
pub struct LightListPass {
    grid: Grid,
    /// Per [`Grid::cull_flags`], built on first use.
    cull: Variants<wgpu::ComputePipeline>,
    stencil: TileStencil,
    /// Clusters: the per-tile depth bounds the slices span, before the assignment.
    bounds: Option<wgpu::ComputePipeline>,
    /// The lists' offsets in the pool, between counting and filling.
    offsets: wgpu::ComputePipeline,
    cull_layout: wgpu::BindGroupLayout,
    shade_layout: wgpu::BindGroupLayout,
    view_layout: wgpu::BindGroupLayout,
    shade: ShadePipelines,
    /// Per view (by its targets), most recent last; at most [`MAX_VIEWS`].
    lists: Vec<ViewLists>,
    /// The view the last frame recorded into `lists`.
    recorded: Option<u64>,
}

/// Views whose lists are kept.
const MAX_VIEWS: usize = 8;

/// Pool entries for `needed`: a quarter more, in steps of 64 Ki entries (so that small
/// changes do not reallocate), at most `max`.
fn grown(needed: u64, max: u64) -> u64 {
    (needed + needed / 4)
        .div_ceil(1 << 16)
        .saturating_mul(1 << 16)
        .min(max)
}

/// The most pool entries a device can bind (2 bytes each, in whole words).
fn max_pool_entries(device: &wgpu::Device) -> u64 {
    let limits = device.limits();
    let bytes = (limits.max_storage_buffer_binding_size as u64).min(limits.max_buffer_size);
    (bytes / 4) * 2
}

impl LightListPass {
    pub fn new(
        device: &wgpu::Device,
        view_layout: &wgpu::BindGroupLayout,
        grid: Grid,
    ) -> LightListPass {
        let cs = wgpu::ShaderStages::COMPUTE;
        let cull_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("light list cull"),
            entries: &[
                texture_entry(0, wgpu::TextureSampleType::Float { filterable: false }),
                storage_entry(1, cs),
                storage_rw_entry(2, cs),
                storage_rw_entry(3, cs),
                storage_rw_entry(4, cs),
                storage_rw_entry(5, cs),
                storage_rw_entry(6, cs),
            ],
        });
        let fs = wgpu::ShaderStages::FRAGMENT;
        let mut entries = deferred_entries(fs);
        entries.push(storage_entry(6, fs));
        entries.push(storage_entry(7, fs));
        entries.push(storage_entry(9, fs));
        // Uniform light windows 1.. (`LIGHT_WINDOWS`; window 0 is the view's table).
        for w in 1..super::LIGHT_WINDOWS_MAX as u32 {
            let mut e = super::uniform_entry(19 + w);
            e.visibility = fs;
            entries.push(e);
        }
        let shade_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("light list shade"),
            entries: &entries,
        });
        LightListPass {
            grid,
            cull: Variants::default(),
            stencil: TileStencil::new(device, view_layout),
            bounds: (grid == Grid::Clusters).then(|| {
                compute_pipeline(
                    device,
                    &ShaderVariant::new("lighting/cluster_bounds.wgsl", &[]),
                    &[view_layout, &cull_layout],
                )
            }),
            offsets: compute_pipeline(
                device,
                &ShaderVariant::new("lighting/list_offsets.wgsl", &[]),
                &[view_layout, &cull_layout],
            ),
            cull_layout,
            shade_layout,
            view_layout: view_layout.clone(),
            shade: ShadePipelines::default(),
            lists: Vec::new(),
            recorded: None,
        }
    }

    /// The buffers and bind groups of one view's lists with a pool of `pool_entries`.
    fn build(
        &self,
        cx: &PassContext<'_>,
        pool_entries: u64,
    ) -> (ListBuffers, [wgpu::BindGroup; 3]) {
        let (n, _) = self.grid.lists(cx.targets.width, cx.targets.height);
        let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
        let buffer = |label, size: u64, usage| {
            cx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size.max(16),
                usage,
                mapped_at_creation: false,
            })
        };
        let tiles = cluster_tiles(cx.targets.width, cx.targets.height) as u64;
        let buffers = ListBuffers {
            // Per list, a part per uniform light window (`LIGHT_WINDOWS`).
            heads: buffer(
                "light list heads",
                n as u64 * super::LIGHT_WINDOWS_MAX as u64 * 8,
                usage,
            ),
            // 16-bit entries, two to a word (shaders/common/packed_lists.wgsl).
            pool: buffer("light list pool", pool_entries.div_ceil(2) * 4, usage),
            measured: buffer(
                "light list measurements",
                16,
                usage | wgpu::BufferUsages::COPY_SRC,
            ),
            tile_bounds: buffer("cluster tile bounds", tiles * 16, usage),
            tile_shadowed: buffer("shadowed tiles", tiles * 4, usage),
        };
        fn entry(binding: u32, b: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
            wgpu::BindGroupEntry {
                binding,
                resource: b.as_entire_binding(),
            }
        }
        let cull = cx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("light list cull"),
            layout: &self.cull_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(&cx.targets.depth.view),
                },
                entry(1, &cx.scene.lights.buffer),
                entry(2, &buffers.heads),
                entry(3, &buffers.pool),
                entry(4, &buffers.tile_bounds),
                entry(5, &buffers.tile_shadowed),
                entry(6, &buffers.measured),
            ],
        });
        let mut entries = deferred_bindings(cx.targets, cx.scene, cx.counters);
        entries.push(entry(6, &buffers.heads));
        entries.push(entry(7, &buffers.pool));
        entries.push(entry(9, &buffers.tile_bounds));
        let window =
            (super::LIGHT_UBO_CAPACITY * crate::render::scene_gpu::LIGHT_UBO_STRIDE) as u64;
        for w in 1..super::LIGHT_WINDOWS_MAX as u32 {
            entries.push(wgpu::BindGroupEntry {
                binding: 19 + w,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &cx.scene.light_ubo,
                    offset: w as u64 * window,
                    size: wgpu::BufferSize::new(window),
                }),
            });
        }
        let shade = cx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("light list shade"),
            layout: &self.shade_layout,
            entries: &entries,
        });
        let stencil = cx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("shadow stencil"),
            layout: &self.stencil.layout,
            entries: &[entry(0, &buffers.tile_shadowed)],
        });
        (buffers, [cull, shade, stencil])
    }

    /// This view's lists, (re)built when the scene's bindings changed or the pool must
    /// grow; the measurements read back since the last frame are taken in first.
    fn view_lists(&mut self, cx: &PassContext<'_>) -> usize {
        let (targets, bindings) = (cx.targets.id, cx.scene.bindings_version);
        let max = max_pool_entries(cx.device);
        let i = match self.lists.iter().position(|v| v.targets == targets) {
            Some(i) => i,
            None => {
                if self.lists.len() >= MAX_VIEWS {
                    self.lists.remove(0);
                }
                let (n, per_list) = self.grid.lists(cx.targets.width, cx.targets.height);
                let pool_entries = (n as u64 * per_list as u64).min(max);
                let (buffers, groups) = self.build(cx, pool_entries);
                self.lists.push(ViewLists {
                    targets,
                    bindings,
                    pool_entries,
                    buffers,
                    groups,
                    readback: Readback {
                        buffer: cx.device.create_buffer(&wgpu::BufferDescriptor {
                            label: Some("light list measurements readback"),
                            size: 16,
                            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                            mapped_at_creation: false,
                        }),
                        state: Default::default(),
                        frame: 0,
                    },
                    last: None,
                    wanted: 0,
                    frame: 0,
                });
                self.lists.len() - 1
            }
        };
        let v = &mut self.lists[i];
        v.readback.map();
        if let Some(m) = v.readback.take() {
            v.last = Some((v.readback.frame, m));
            if m.entries as u64 > m.capacity as u64 {
                v.wanted = v.wanted.max(grown(m.entries as u64, max));
            }
        }
        if v.bindings != bindings || v.wanted > v.pool_entries {
            let pool_entries = v.wanted.max(v.pool_entries);
            let (buffers, groups) = self.build(cx, pool_entries);
            let v = &mut self.lists[i];
            (v.bindings, v.pool_entries, v.buffers, v.groups) =
                (bindings, pool_entries, buffers, groups);
        }
        i
    }

    /// Culls, then shades into `target`; with `split`, the culling flags the tiles that
    /// shadow-mapped lights reach, the shadow stencil marks them, and only those run the
    /// SHADOWS variant.
    fn run(&mut self, cx: &mut PassContext<'_>) {
        let target = cx.shade_target();
        let i = self.view_lists(cx);
        self.recorded = Some(self.lists[i].targets);
        let cones = !cx.plan.flags.contains(&"POINT_LIGHTS_ONLY");
        let (path, layouts) = (
            self.grid.cull_path(),
            [&self.view_layout, &self.cull_layout],
        );
        let grid = self.grid;
        for count in [true, false] {
            self.cull
                .get(grid.cull_flags(cones, cx.plan.split && count, count), |f| {
                    compute_pipeline(cx.device, &ShaderVariant::new(path, f), &layouts)
                });
        }
        let count_cull = self.cull.built(grid.cull_flags(cones, cx.plan.split, true));
        let fill_cull = self.cull.built(grid.cull_flags(cones, false, false));
        let v = &mut self.lists[i];
        v.frame += 1;
        let (buffers, [cull_group, shade_group, stencil_group]) = (&v.buffers, &v.groups);
        cx.encoder.clear_buffer(&buffers.heads, 0, None);
        // Entries are OR-ed into their word's half (shaders/common/packed_lists.wgsl).
        cx.encoder.clear_buffer(&buffers.pool, 0, None);
        cx.encoder.clear_buffer(&buffers.measured, 0, None);
        if cx.plan.split {
            cx.encoder.clear_buffer(&buffers.tile_shadowed, 0, None);
        }
        let ts = cx.timer.compute_pass_writes(self.grid.names()[0]);
        {
            let mut pass = cx.encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("light list cull"),
                timestamp_writes: ts,
            });
            pass.set_bind_group(0, cx.view_group, &[]);
            pass.set_bind_group(1, cull_group, &[]);
            if let Some(bounds) = &self.bounds {
                pass.set_pipeline(bounds);
                let tiles = cluster_tiles(cx.targets.width, cx.targets.height);
                pass.dispatch_workgroups(tiles.div_ceil(64), 1, 1);
            }
            let (x, y) =
                self.grid
                    .dispatch(cx.targets.width, cx.targets.height, cx.scene.light_count);
            pass.set_pipeline(count_cull);
            pass.dispatch_workgroups(x, y, 1);
            pass.set_pipeline(&self.offsets);
            pass.dispatch_workgroups(1, 1, 1);
            pass.set_pipeline(fill_cull);
            pass.dispatch_workgroups(x, y, 1);
        }
        if v.readback.state() == IDLE {
            cx.encoder
                .copy_buffer_to_buffer(&buffers.measured, 0, &v.readback.buffer, 0, 16);
            v.readback.frame = v.frame;
            v.readback.set(COPIED);
        }
        let (lists, _) = self.grid.lists(cx.targets.width, cx.targets.height);
        cx.stats.light_lists = Some(list_stats(self.grid, lists, v));
        if cx.plan.split {
            let ts = cx.timer.pass_writes("shadow_stencil");
            let tiles = cluster_tiles(cx.targets.width, cx.targets.height);
            self.stencil.draw(
                cx.encoder,
                cx.view_group,
                stencil_group,
                cx.targets,
                tiles,
                ts,
            );
        }
        let ts = cx.timer.pass_writes(self.grid.names()[1]);
        self.shade.draw(
            cx.device,
            cx.encoder,
            "light list shade",
            self.grid.shade_path(),
            cx.plan.flags,
            &[&self.view_layout, &self.shade_layout],
            [cx.view_group, shade_group],
            cx.targets,
            target,
            cx.plan.split,
            ts,
        );
    }
}

/// The stats of view `v`'s lists: the pool as this frame has it, and the latest
/// measurements read back.
fn list_stats(grid: Grid, lists: u32, v: &ViewLists) -> LightListStats {
    let last = v.last.map(|(frame, m)| (v.frame - frame, m));
    LightListStats {
        grid: grid.noun(),
        lists,
        pool_entries: v.pool_entries,
        measured_frames_ago: last.map(|(ago, _)| ago),
        entries_needed: last.map(|(_, m)| m.entries as u64),
        overflowing: last.map(|(_, m)| m.overflowing),
        longest: last.map(|(_, m)| m.longest),
    }
}

impl Pass for LightListPass {
    fn name(&self) -> &'static str {
        match self.grid {
            Grid::Tiles => "tiled",
            Grid::Clusters => "clustered",
        }
    }

    fn declare(&self, plan: &FramePlan<'_>) -> PassDecl {
        let method = match self.grid {
            Grid::Tiles => LightingMethod::DeferredTiled,
            Grid::Clusters => LightingMethod::DeferredClustered,
        };
        let [cull, shade] = self.grid.names();
        plan.deferred_reads()
            .writes([plan.shaded()])
            .subpass(cull)
            .subpass_unless("shadow_stencil", plan.stencil_skip())
            .subpass(shade)
            .skip_if(plan.method_skip(method))
    }

    fn record(&mut self, cx: &mut PassContext<'_>) {
        self.run(cx);
    }

    fn after_submit(&mut self, device: &wgpu::Device, waited: bool, stats: &mut FrameStats) {
        let Some(targets) = self.recorded.take() else {
            return;
        };
        let Some(v) = self.lists.iter_mut().find(|v| v.targets == targets) else {
            return;
        };
        v.readback.map();
        if waited && v.readback.state() == MAPPING {
            let _ = device.poll(wgpu::PollType::wait_indefinitely());
        }
        if let Some(m) = v.readback.take() {
            v.last = Some((v.readback.frame, m));
            if m.entries as u64 > m.capacity as u64 {
                v.wanted = v
                    .wanted
                    .max(grown(m.entries as u64, max_pool_entries(device)));
            }
            if let Some(s) = &mut stats.light_lists {
                *s = list_stats(self.grid, s.lists, v);
            }
        }
    }
}
