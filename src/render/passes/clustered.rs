//! Light-list lighting, tiled and clustered: a compute pass culls lights into
//! per-tile or per-cluster lists, then a full-screen pass shades each pixel from its
//! list. A list that overflows its capacity, or would hold a light index above 65,535
//! (entries are 16-bit), makes its pixels loop over every light.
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
use crate::render::graph::BindGroupCache;
use crate::render::graph::PassDecl;
use crate::render::graph::pass::{FramePlan, Pass, PassContext};
use crate::render::shader_lib::ShaderVariant;

pub const TILE: u32 = 16;
/// Lights a tile lists before it falls back to every light.
pub const TILE_CAPACITY: u32 = 1024;
pub const CLUSTER_TILE: u32 = 16;
pub const CLUSTER_SLICES: u32 = 4;
/// Lights a cluster lists before it falls back to every light.
pub const CLUSTER_CAPACITY: u32 = 256;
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
    fn cull_flags(self, cones: bool, shadow_tiles: bool) -> &'static [&'static str] {
        match (self == Grid::Clusters && cones, shadow_tiles) {
            (false, false) => &[],
            (true, false) => &["SPOT_CONES"],
            (false, true) => &["SHADOW_TILES"],
            (true, true) => &["SPOT_CONES", "SHADOW_TILES"],
        }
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

    /// (number of lists, capacity of each) at this output size.
    pub fn lists(self, width: u32, height: u32) -> (u32, u32) {
        match self {
            Grid::Tiles => (width.div_ceil(TILE) * height.div_ceil(TILE), TILE_CAPACITY),
            Grid::Clusters => (
                cluster_tiles(width, height) * CLUSTER_SLICES,
                CLUSTER_CAPACITY,
            ),
        }
    }

    fn dispatch(self, width: u32, height: u32, lights: u32) -> (u32, u32) {
        match self {
            Grid::Tiles => (width.div_ceil(TILE), height.div_ceil(TILE)),
            Grid::Clusters => (lights.div_ceil(64).max(1), 1),
        }
    }
}

#[derive(Debug)]
struct ListBuffers {
    counts: wgpu::Buffer,
    lights: wgpu::Buffer,
    /// Per tile: (nearest, farthest) view distance of its geometry (clusters only).
    tile_bounds: wgpu::Buffer,
    /// Per 16×16 tile: 1 when a shadow-mapped light is listed there (split frames).
    tile_shadowed: wgpu::Buffer,
}

#[derive(Debug)]
pub struct LightListPass {
    grid: Grid,
    /// Per [`Grid::cull_flags`], built on first use.
    cull: Variants<wgpu::ComputePipeline>,
    stencil: TileStencil,
    /// Clusters: the per-tile depth bounds the slices span, before the assignment.
    bounds: Option<wgpu::ComputePipeline>,
    cull_layout: wgpu::BindGroupLayout,
    shade_layout: wgpu::BindGroupLayout,
    view_layout: wgpu::BindGroupLayout,
    shade: ShadePipelines,
    /// The lists and their cull, shade and shadow-stencil bind groups, by the scene's
    /// bindings and the view's targets.
    lists: BindGroupCache<(u64, u64), (ListBuffers, [wgpu::BindGroup; 3])>,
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
            ],
        });
        let fs = wgpu::ShaderStages::FRAGMENT;
        let mut entries = deferred_entries(fs);
        entries.push(storage_entry(6, fs));
        entries.push(storage_entry(7, fs));
        entries.push(storage_entry(9, fs));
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
            cull_layout,
            shade_layout,
            view_layout: view_layout.clone(),
            shade: ShadePipelines::default(),
            lists: BindGroupCache::default(),
        }
    }

    /// Culls, then shades into `target`; with `split`, the culling flags the tiles that
    /// shadow-mapped lights reach, the shadow stencil marks them, and only those run the
    /// SHADOWS variant.
    #[allow(clippy::too_many_arguments)]
    fn run(&mut self, cx: &mut PassContext<'_>) {
        let target = cx.shade_target();
        let key = (cx.scene.bindings_version, cx.targets.id);
        let (cull_layout, shade_layout, stencil_layout) =
            (&self.cull_layout, &self.shade_layout, &self.stencil.layout);
        let grid = self.grid;
        let (buffers, [cull_group, shade_group, stencil_group]) = self.lists.get(key, || {
            let (n, cap) = grid.lists(cx.targets.width, cx.targets.height);
            let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
            let counts = cx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("light list counts"),
                size: n as u64 * 4,
                usage,
                mapped_at_creation: false,
            });
            // 16-bit entries, two to a word (shaders/common/packed_lists.wgsl).
            let lights = cx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("light lists"),
                size: n as u64 * cap as u64 * 2,
                usage,
                mapped_at_creation: false,
            });
            let tile_bounds = cx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("cluster tile bounds"),
                size: cluster_tiles(cx.targets.width, cx.targets.height) as u64 * 16,
                usage,
                mapped_at_creation: false,
            });
            let tile_shadowed = cx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("shadowed tiles"),
                size: cluster_tiles(cx.targets.width, cx.targets.height) as u64 * 4,
                usage,
                mapped_at_creation: false,
            });
            let buffers = ListBuffers {
                counts,
                lights,
                tile_bounds,
                tile_shadowed,
            };
            let cull = cx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("light list cull"),
                layout: cull_layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::TextureView(&cx.targets.depth.view),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: cx.scene.lights.buffer.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: buffers.counts.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 3,
                        resource: buffers.lights.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 4,
                        resource: buffers.tile_bounds.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 5,
                        resource: buffers.tile_shadowed.as_entire_binding(),
                    },
                ],
            });
            let mut entries = deferred_bindings(cx.targets, cx.scene, cx.counters);
            entries.push(wgpu::BindGroupEntry {
                binding: 6,
                resource: buffers.counts.as_entire_binding(),
            });
            entries.push(wgpu::BindGroupEntry {
                binding: 7,
                resource: buffers.lights.as_entire_binding(),
            });
            entries.push(wgpu::BindGroupEntry {
                binding: 9,
                resource: buffers.tile_bounds.as_entire_binding(),
            });
            let shade = cx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("light list shade"),
                layout: shade_layout,
                entries: &entries,
            });
            let stencil = cx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("shadow stencil"),
                layout: stencil_layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: buffers.tile_shadowed.as_entire_binding(),
                }],
            });
            (buffers, [cull, shade, stencil])
        });
        let cones = !cx.plan.flags.contains(&"POINT_LIGHTS_ONLY");
        let (path, layouts) = (
            self.grid.cull_path(),
            [&self.view_layout, &self.cull_layout],
        );
        let cull = self
            .cull
            .get(self.grid.cull_flags(cones, cx.plan.split), |f| {
                compute_pipeline(cx.device, &ShaderVariant::new(path, f), &layouts)
            });
        cx.encoder.clear_buffer(&buffers.counts, 0, None);
        // Entries are OR-ed into their word's half (shaders/common/packed_lists.wgsl).
        cx.encoder.clear_buffer(&buffers.lights, 0, None);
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
            pass.set_pipeline(cull);
            let (x, y) =
                self.grid
                    .dispatch(cx.targets.width, cx.targets.height, cx.scene.light_count);
            pass.dispatch_workgroups(x, y, 1);
        }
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
}
