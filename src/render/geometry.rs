//! What the G-buffer pass draws of a view: each instance's level of detail (chosen by
//! its projected simplification error, with hysteresis) and two-phase occlusion culling
//! on the GPU (`shaders/gbuffer/occlusion.wgsl`).
//!
//! Occlusion culling is conservative whatever moved: the G-buffer first draws the
//! instances that were visible in the view's previous frame, builds a depth pyramid of
//! that partial depth, tests every instance's box against it and then draws those not
//! hidden that the first draws missed. The partial depth is never nearer than the
//! finished frame's, so an instance is culled only where the finished frame would
//! hide it anyway; a moving camera or moving instances cost late draws, not errors.

use super::scene_gpu::{Draw, SceneGpu};
use crate::frame::FrameData;
use serde::Serialize;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A level is left for a coarser one only once that one's projected error is below
/// this fraction of the threshold (and for a finer one once its own exceeds the
/// threshold), so an instance near a switching distance keeps its level.
pub const HYSTERESIS: f32 = 0.7;

/// Levels of detail the occlusion shader counts drawn triangles for (a mesh's levels
/// beyond it are counted with the last).
pub const COUNTED_LEVELS: usize = 4;

/// The G-buffer's geometry this frame: levels of detail and occlusion culling.
#[derive(Clone, Debug, Default, Serialize)]
pub struct GeometryStats {
    /// Whether levels were chosen by projected error (`lod`), or all forced to one.
    pub lod: bool,
    pub lod_error_px: f32,
    pub forced_lod: Option<u32>,
    /// Instances and triangles the G-buffer drew at each level (0: full detail).
    pub instances_per_level: Vec<u32>,
    pub triangles_per_level: Vec<u64>,
    /// Triangles the G-buffer drew, and what it would have drawn at full detail with
    /// nothing culled.
    pub gbuffer_triangles: u64,
    pub full_triangles: u64,
    /// Instances whose level changed since the view's previous frame.
    pub level_switches: u32,
    /// Whether occlusion culling was asked for, instances tested, and those culled
    /// (drawn in neither phase).
    pub occlusion: bool,
    pub occlusion_tested: u32,
    pub occlusion_culled: u32,
    /// Instances drawn in the first phase (visible last frame) and in the second (not
    /// hidden behind the first phase's depth, but not visible last frame).
    pub occlusion_early: u32,
    pub occlusion_late: u32,
    /// Why no instance was tested, or why every one was drawn in the first phase.
    pub occlusion_reason: Option<String>,
    /// Instances the test found hidden (culled, or drawn in the first phase but hidden
    /// now: the next frame leaves them to the second).
    pub occlusion_hidden: u32,
    /// The frame whose GPU counts the occlusion and per-level numbers are: 0 for this
    /// frame; 1 or more where the renderer did not wait for the GPU (those of the
    /// newest finished frame).
    pub counts_frames_old: u32,
}

/// The level of an instance at `distance` (to its bounding sphere) whose mesh levels
/// have object-space `errors` (level 0 first, 0.0), drawn at `scale`, in a view where
/// one unit at distance 1 spans `pixels_per_unit` pixels; `previous` is its last level.
pub fn choose_level(
    errors: &[f32],
    scale: f32,
    distance: f32,
    pixels_per_unit: f32,
    threshold_px: f32,
    previous: Option<usize>,
) -> usize {
    if errors.len() <= 1 || !(distance > 0.0) || !(threshold_px > 0.0) {
        return 0;
    }
    let px = |k: usize| errors[k] * scale * pixels_per_unit / distance;
    let coarsest_within = |limit: f32| (0..errors.len()).rev().find(|&k| px(k) <= limit);
    match previous.filter(|&p| p < errors.len()) {
        None => coarsest_within(threshold_px).unwrap_or(0),
        Some(p) if px(p) > threshold_px => coarsest_within(threshold_px).unwrap_or(0),
        Some(p) => coarsest_within(threshold_px * HYSTERESIS)
            .filter(|&k| k > p)
            .unwrap_or(p),
    }
}

/// One run of the G-buffer's indirect draws: `draw`'s state at its level, over the
/// argument entries `first..first + count` (one per instance slot).
#[derive(Clone, Copy, Debug)]
pub struct IndirectGroup {
    pub draw: Draw,
    pub first: u32,
    pub count: u32,
}

/// This frame's GPU occlusion culling, for the G-buffer pass (`passes::occlusion`).
#[derive(Clone, Debug)]
pub struct OcclusionFrame {
    pub groups: Vec<IndirectGroup>,
    /// Argument entries (instance slots).
    pub count: u32,
    pub params: wgpu::Buffer,
    pub entries: wgpu::Buffer,
    pub visible: wgpu::Buffer,
    /// Indirect arguments of the first phase and of the second.
    pub early: wgpu::Buffer,
    pub late: wgpu::Buffer,
    pub counts: wgpu::Buffer,
    /// Quarter-resolution depth pyramid, all levels.
    pub pyramid: wgpu::Texture,
    /// Where the pass copies `counts` for the stats, when that buffer is free.
    pub readback: Option<wgpu::Buffer>,
}

/// `gbuffer/occlusion.wgsl`'s `Params`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct CullParams {
    clip_from_world: [[f32; 4]; 4],
    size: [u32; 2],
    count: u32,
    levels: u32,
}

/// `gbuffer/occlusion.wgsl`'s `Entry`: an instance slot's world box, frame instance and
/// level.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct CullEntry {
    min: [f32; 3],
    instance: u32,
    max: [f32; 3],
    level: u32,
}

/// `wgpu::util::DrawIndexedIndirectArgs`, as plain bytes.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct IndexedArgs {
    index_count: u32,
    instance_count: u32,
    first_index: u32,
    base_vertex: i32,
    first_instance: u32,
}

/// Drawn early, drawn late, culled, tested; then triangles and instances drawn per
/// counted level; then instances found hidden.
const COUNTS: usize = 5 + 2 * COUNTED_LEVELS;

/// After this many tested frames in a row that found nothing hidden, the test runs
/// only every [`QUIET_PERIOD`]th frame (the others draw everything: always exact)
/// until one finds something hidden again.
pub const QUIET_FRAMES: u32 = 2;
pub const QUIET_PERIOD: u64 = 8;

#[derive(Debug)]
enum ReadState {
    Idle,
    /// The frame being recorded copies its counts out.
    Requested,
    /// Mapping the counts of frame `.1`; the flag is set once mapped.
    Pending(Arc<AtomicBool>, u64),
}

/// The per-view GPU buffers of the occlusion test, grown as needed.
#[derive(Debug)]
struct CullBuffers {
    capacity: u64,
    params: wgpu::Buffer,
    entries: wgpu::Buffer,
    early: wgpu::Buffer,
    late: wgpu::Buffer,
    counts: wgpu::Buffer,
    readback: wgpu::Buffer,
    state: ReadState,
    /// Per frame instance: visible at the end of the last frame (a `u32`).
    visible: Option<(wgpu::Buffer, (usize, usize))>,
    pyramid: Option<wgpu::Texture>,
}

/// The per-view state behind [`GeometryStats`]: last levels and the occlusion buffers.
#[derive(Debug, Default)]
pub struct ViewGeometry {
    /// Per frame instance: its level last frame (`u8::MAX`: not drawn).
    levels: Vec<u8>,
    levels_for: Option<(usize, usize)>,
    cull: Option<CullBuffers>,
    /// Frames selected so far, and whether this one is culled on the GPU.
    frame: u64,
    culling: bool,
    /// The newest counts read back, and their frame.
    last_counts: Option<([u32; COUNTS], u64)>,
    /// Tested frames in a row, up to the newest counts, that found nothing hidden.
    quiet: u32,
}

fn buffer(
    device: &wgpu::Device,
    label: &str,
    size: u64,
    usage: wgpu::BufferUsages,
) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size.max(16),
        usage,
        mapped_at_creation: false,
    })
}

impl ViewGeometry {
    /// Chooses the levels and fills `scene`'s G-buffer draw list, or its indirect
    /// draws and occlusion test ([`SceneGpu::occlusion`]) when `gbuffer` (the frame
    /// draws one).
    pub fn select(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        frame: &FrameData,
        scene: &mut SceneGpu,
        gbuffer: bool,
    ) -> GeometryStats {
        let g = frame.view.settings.geometry;
        let mut stats = GeometryStats {
            lod: g.lod && g.force_lod.is_none(),
            lod_error_px: g.lod_error_px,
            forced_lod: g.force_lod,
            occlusion: g.occlusion,
            ..Default::default()
        };
        scene.occlusion = None;
        self.frame += 1;
        self.culling = false;
        self.poll_counts(device, false);

        let key_instances = (frame.instances.len(), Arc::as_ptr(&frame.assets) as usize);
        if self.levels_for != Some(key_instances) {
            self.levels = vec![u8::MAX; frame.instances.len()];
            self.levels_for = Some(key_instances);
        }
        let view = &frame.view;
        let eye = view.position();
        let pixels_per_unit = view.height as f32 * 0.5 / (view.yfov * 0.5).tan().max(1e-6);
        // Per slot of the draws: instance, level.
        let mut slots: Vec<(u32, u8)> = Vec::new();
        for d in &scene.draws {
            let mesh = &scene.meshes[d.mesh as usize];
            for slot in d.first_instance..d.first_instance + d.instance_count {
                let i = scene.slot_instances[slot as usize];
                let inst = &frame.instances[i as usize];
                let level = if let Some(f) = g.force_lod {
                    (f as usize).min(mesh.lods.len() - 1)
                } else if g.lod {
                    let b = &inst.bounds;
                    let distance = (b.center() - eye).length() - b.half_extent().length();
                    let scale = crate::math::max_axis_scale(&inst.world);
                    let prev = self.levels[i as usize];
                    choose_level(
                        &mesh.lod_errors,
                        scale,
                        distance.max(view.near),
                        pixels_per_unit,
                        g.lod_error_px,
                        (prev != u8::MAX).then_some(prev as usize),
                    )
                } else {
                    0
                };
                let prev = self.levels[i as usize];
                if prev != u8::MAX && prev as usize != level {
                    stats.level_switches += 1;
                }
                self.levels[i as usize] = level as u8;
                slots.push((slot, level as u8));
            }
        }
        let mut drawn_levels = vec![0u8; frame.instances.len()];
        for &(slot, level) in &slots {
            drawn_levels[scene.slot_instances[slot as usize] as usize] = level;
        }
        if scene.instance_levels != drawn_levels {
            scene.instance_levels = drawn_levels;
            scene.levels_version += 1;
        }
        let levels = scene.meshes.iter().map(|m| m.lods.len()).max().unwrap_or(1);
        stats.instances_per_level = vec![0; levels];
        stats.triangles_per_level = vec![0; levels];
        for (d, run) in runs(scene, &slots) {
            let mesh = &scene.meshes[d.mesh as usize];
            stats.full_triangles += run.len() as u64 * mesh.lods[0].1 as u64 / 3;
        }
        let indirect = device
            .features()
            .contains(wgpu::Features::INDIRECT_FIRST_INSTANCE);
        if g.occlusion && !gbuffer {
            stats.occlusion_reason = Some("the frame draws no G-buffer".into());
        } else if g.occlusion && !indirect {
            stats.occlusion_reason = Some(
                "the adapter cannot draw indirect with a first instance \
                 (INDIRECT_FIRST_INSTANCE): everything is drawn"
                    .into(),
            );
        } else if g.occlusion && self.quiet >= QUIET_FRAMES && self.frame % QUIET_PERIOD != 0 {
            stats.occlusion_reason = Some(format!(
                "the last {} tests found nothing hidden: the test runs every {QUIET_PERIOD}th \
                 frame until one does, and this frame draws everything",
                self.quiet
            ));
        } else if g.occlusion {
            self.prepare_culling(device, queue, frame, scene, &slots, &mut stats);
            self.culling = true;
            return stats;
        } else {
            stats.occlusion_reason = Some("occlusion culling is off".into());
        }
        // The G-buffer's own list, grouped by draw and level.
        let reduced = slots.iter().any(|s| s.1 != 0);
        let mut draws = Vec::new();
        let mut data = Vec::new();
        for (d, run) in runs(scene, &slots) {
            let mesh = &scene.meshes[d.mesh as usize];
            for level in 0..mesh.lods.len() as u8 {
                let first = data.len() as u32;
                for &(slot, l) in run {
                    if l == level {
                        data.push(scene.gpu_instances[slot as usize]);
                    }
                }
                let count = data.len() as u32 - first;
                if count == 0 {
                    continue;
                }
                let tris = count as u64 * mesh.lods[level as usize].1 as u64 / 3;
                stats.instances_per_level[level as usize] += count;
                stats.triangles_per_level[level as usize] += tris;
                stats.gbuffer_triangles += tris;
                draws.push(Draw {
                    lod: level as u32,
                    first_instance: first,
                    instance_count: count,
                    ..d
                });
            }
        }
        scene.gbuffer_draws = draws;
        scene.gbuffer_reduced = reduced;
        if reduced {
            if data.is_empty() {
                data.push(bytemuck::Zeroable::zeroed());
            }
            if scene
                .gbuffer_instances
                .write(device, queue, bytemuck::cast_slice(&data))
            {
                scene.gbuffer_instances_version += 1;
            }
        }
        stats
    }

    /// Writes this frame's indirect arguments and cull entries, one per slot grouped by
    /// draw and level, and hands the G-buffer pass its [`OcclusionFrame`].
    fn prepare_culling(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        frame: &FrameData,
        scene: &mut SceneGpu,
        slots: &[(u32, u8)],
        stats: &mut GeometryStats,
    ) {
        let mut groups = Vec::new();
        let mut args: Vec<IndexedArgs> = Vec::new();
        let mut entries: Vec<CullEntry> = Vec::new();
        for (d, run) in runs(scene, slots) {
            let mesh = &scene.meshes[d.mesh as usize];
            if mesh.index_count == 0 {
                continue;
            }
            for level in 0..mesh.lods.len() as u8 {
                let first = args.len() as u32;
                let (first_index, index_count) = mesh.lods[level as usize];
                for &(slot, l) in run.iter().filter(|s| s.1 == level) {
                    let i = scene.slot_instances[slot as usize];
                    let b = &frame.instances[i as usize].bounds;
                    args.push(IndexedArgs {
                        index_count,
                        instance_count: 1,
                        first_index,
                        base_vertex: 0,
                        first_instance: slot,
                    });
                    entries.push(CullEntry {
                        min: b.min.to_array(),
                        instance: i,
                        max: b.max.to_array(),
                        level: (l as u32).min(COUNTED_LEVELS as u32 - 1),
                    });
                }
                let count = args.len() as u32 - first;
                if count > 0 {
                    groups.push(IndirectGroup {
                        draw: Draw {
                            lod: level as u32,
                            ..d
                        },
                        first,
                        count,
                    });
                }
            }
        }
        let n = args.len() as u64;
        let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
        if self.cull.as_ref().is_none_or(|c| c.capacity < n) {
            let capacity = n.max(64).next_power_of_two();
            let args_usage = storage | wgpu::BufferUsages::INDIRECT;
            let args_bytes = capacity * size_of::<IndexedArgs>() as u64;
            self.cull = Some(CullBuffers {
                capacity,
                params: buffer(
                    device,
                    "occlusion params",
                    size_of::<CullParams>() as u64,
                    wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                ),
                entries: buffer(
                    device,
                    "occlusion entries",
                    capacity * size_of::<CullEntry>() as u64,
                    storage,
                ),
                early: buffer(device, "occlusion early draws", args_bytes, args_usage),
                late: buffer(device, "occlusion late draws", args_bytes, args_usage),
                counts: buffer(
                    device,
                    "occlusion counts",
                    (COUNTS * 4) as u64,
                    storage | wgpu::BufferUsages::COPY_SRC,
                ),
                readback: buffer(
                    device,
                    "occlusion counts readback",
                    (COUNTS * 4) as u64,
                    wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                ),
                state: ReadState::Idle,
                visible: None,
                pyramid: None,
            });
        }
        let c = self.cull.as_mut().expect("created above");
        let key = (frame.instances.len(), Arc::as_ptr(&frame.assets) as usize);
        if c.visible.as_ref().is_none_or(|v| v.1 != key) {
            let b = buffer(
                device,
                "occlusion visibility",
                4 * frame.instances.len() as u64,
                storage,
            );
            queue.write_buffer(
                &b,
                0,
                bytemuck::cast_slice(&vec![1u32; frame.instances.len().max(4)]),
            );
            c.visible = Some((b, key));
            stats.occlusion_reason = Some(
                "no visibility from an earlier frame of this view and scene: every instance \
                 is drawn in the first phase"
                    .into(),
            );
        }
        let view = &frame.view;
        let (w, h) = (view.width.max(1), view.height.max(1));
        let size = wgpu::Extent3d {
            width: (w / 4).max(1),
            height: (h / 4).max(1),
            depth_or_array_layers: 1,
        };
        if c.pyramid.as_ref().is_none_or(|p| p.size() != size) {
            c.pyramid = Some(device.create_texture(&wgpu::TextureDescriptor {
                label: Some("occlusion depth pyramid"),
                size,
                mip_level_count: size.max_mips(wgpu::TextureDimension::D2),
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::R32Float,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::STORAGE_BINDING,
                view_formats: &[],
            }));
        }
        let pyramid = c.pyramid.clone().expect("created above");
        let params = CullParams {
            clip_from_world: (view.clip_from_view * view.view_from_world).to_cols_array_2d(),
            size: [w, h],
            count: n as u32,
            levels: pyramid.mip_level_count(),
        };
        queue.write_buffer(&c.params, 0, bytemuck::bytes_of(&params));
        if n > 0 {
            queue.write_buffer(&c.entries, 0, bytemuck::cast_slice(&entries));
            queue.write_buffer(&c.early, 0, bytemuck::cast_slice(&args));
            queue.write_buffer(&c.late, 0, bytemuck::cast_slice(&args));
        }
        queue.write_buffer(&c.counts, 0, bytemuck::cast_slice(&[0u32; COUNTS]));
        let readback = matches!(c.state, ReadState::Idle).then(|| {
            c.state = ReadState::Requested;
            c.readback.clone()
        });
        scene.occlusion = Some(OcclusionFrame {
            groups,
            count: n as u32,
            params: c.params.clone(),
            entries: c.entries.clone(),
            visible: c.visible.as_ref().expect("created above").0.clone(),
            early: c.early.clone(),
            late: c.late.clone(),
            counts: c.counts.clone(),
            pyramid,
            readback,
        });
    }

    /// After the frame's submission: maps the counts the G-buffer pass copied out.
    pub fn submitted(&mut self) {
        let Some(c) = self.cull.as_mut() else {
            return;
        };
        if matches!(c.state, ReadState::Requested) {
            let done = Arc::new(AtomicBool::new(false));
            let flag = done.clone();
            c.readback
                .slice(..)
                .map_async(wgpu::MapMode::Read, move |res| {
                    flag.store(res.is_ok(), Ordering::Release)
                });
            c.state = ReadState::Pending(done, self.frame);
        }
    }

    /// Reads mapped counts into `last_counts`; with `wait`, waits for them.
    fn poll_counts(&mut self, device: &wgpu::Device, wait: bool) {
        let Some(c) = self.cull.as_mut() else {
            return;
        };
        let ReadState::Pending(done, frame) = &c.state else {
            return;
        };
        let frame = *frame;
        let _ = device.poll(if wait {
            wgpu::PollType::wait_indefinitely()
        } else {
            wgpu::PollType::Poll
        });
        if !done.load(Ordering::Acquire) {
            return;
        }
        let mut counts = [0u32; COUNTS];
        if let Ok(bytes) = c.readback.slice(..).get_mapped_range() {
            counts.copy_from_slice(bytemuck::cast_slice(&bytes[..COUNTS * 4]));
            self.last_counts = Some((counts, frame));
            self.quiet = if counts[COUNTS - 1] == 0 {
                self.quiet + 1
            } else {
                0
            };
        }
        c.readback.unmap();
        c.state = ReadState::Idle;
    }

    /// Fills `stats` from the GPU's counts once the frame (or, with `wait` false, the
    /// newest finished frame) is done; a frame drawn without culling is left alone.
    pub fn finish_stats(&mut self, device: &wgpu::Device, wait: bool, stats: &mut GeometryStats) {
        if !self.culling {
            return;
        }
        self.poll_counts(device, wait);
        let Some((c, frame)) = self.last_counts else {
            return;
        };
        let age = (self.frame - frame) as u32;
        stats.occlusion_early = c[0];
        stats.occlusion_late = c[1];
        stats.occlusion_culled = c[2];
        stats.occlusion_tested = c[3];
        stats.occlusion_hidden = c[COUNTS - 1];
        stats.counts_frames_old = age;
        let levels = stats.instances_per_level.len();
        for l in 0..levels.min(COUNTED_LEVELS) {
            stats.triangles_per_level[l] = c[4 + l] as u64;
            stats.instances_per_level[l] = c[4 + COUNTED_LEVELS + l];
        }
        stats.gbuffer_triangles = stats.triangles_per_level.iter().sum();
    }
}

/// `scene.draws` with each draw's run of `slots` (slot, level).
fn runs<'a>(
    scene: &'a SceneGpu,
    slots: &'a [(u32, u8)],
) -> impl Iterator<Item = (Draw, &'a [(u32, u8)])> + 'a {
    let mut n = 0usize;
    scene.draws.iter().map(move |d| {
        let run = &slots[n..n + d.instance_count as usize];
        n += d.instance_count as usize;
        (*d, run)
    })
}
