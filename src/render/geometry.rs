//! What the G-buffer pass draws of a view: each instance's level of detail (chosen by
//! its projected simplification error, with hysteresis) and occlusion culling against
//! a depth pyramid of the previous frame's G-buffer depth, read back to the CPU.
//!
//! Occlusion culling is exact, not approximate: the pyramid is used only while the
//! view, the instances and their chosen levels are those of the frame whose depth it
//! holds, so an instance is culled only where its nearest possible depth lies behind
//! the farthest depth already drawn over every pixel it could cover. Any change (first
//! frame, camera move or cut, moving instances, a level switch) draws everything and
//! the stats say why.

use super::scene_gpu::{Draw, SceneGpu};
use crate::frame::FrameData;
use glam::{Mat4, Vec3, Vec4};
use serde::Serialize;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A level is left for a coarser one only once that one's projected error is below
/// this fraction of the threshold (and for a finer one once its own exceeds the
/// threshold), so an instance near a switching distance keeps its level.
pub const HYSTERESIS: f32 = 0.7;

/// Relative depth margin of the occlusion test (reverse-Z values compared in f32).
const DEPTH_MARGIN: f32 = 1e-4;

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
    /// Whether occlusion culling was asked for, instances tested, and those culled.
    pub occlusion: bool,
    pub occlusion_tested: u32,
    pub occlusion_culled: u32,
    /// Why no instance was tested this frame.
    pub occlusion_reason: Option<String>,
    /// CPU time reading the previous depth back and reducing it to a pyramid.
    pub pyramid_ms: f64,
    /// The G-buffer depth was copied out this frame for the next frame's test.
    pub depth_copied: bool,
}

/// What the previous frame's depth must match to be tested against.
#[derive(Clone, Debug, PartialEq)]
struct Key {
    clip_from_world: [u32; 16],
    size: (u32, u32),
    instances_generation: u64,
    instances: usize,
    visible: (usize, usize),
    assets: usize,
    lightmaps: Option<u64>,
    /// Per instance slot of the frame's draws: its level.
    levels: Vec<u8>,
}

#[derive(Debug)]
struct Readback {
    buffer: wgpu::Buffer,
    size: (u32, u32),
    row_bytes: u32,
    /// The frame that filled it; `None` while idle.
    pending: Option<(Key, wgpu::SubmissionIndex, Arc<AtomicBool>)>,
}

/// Max-reduced (farthest, reverse-Z minimum) depth, finest level first.
#[derive(Debug)]
pub struct DepthPyramid {
    levels: Vec<(u32, u32, Vec<f32>)>,
}

impl DepthPyramid {
    /// Builds the pyramid of a `width × height` reverse-Z depth image.
    pub fn new(width: u32, height: u32, depth: Vec<f32>) -> DepthPyramid {
        let mut levels = vec![(width, height, depth)];
        loop {
            let (w, h, d) = levels.last().expect("one level");
            if *w <= 1 && *h <= 1 {
                break;
            }
            let (nw, nh) = (w.div_ceil(2), h.div_ceil(2));
            let mut next = Vec::with_capacity((nw * nh) as usize);
            for y in 0..nh {
                for x in 0..nw {
                    let mut m = f32::INFINITY;
                    for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                        let (sx, sy) = ((2 * x + dx).min(w - 1), (2 * y + dy).min(h - 1));
                        m = m.min(d[(sy * w + sx) as usize]);
                    }
                    next.push(m);
                }
            }
            levels.push((nw, nh, next));
        }
        DepthPyramid { levels }
    }

    /// The farthest depth over the pixels `x0..=x1`, `y0..=y1` of the finest level.
    pub fn farthest(&self, x0: u32, y0: u32, x1: u32, y1: u32) -> f32 {
        let span = (x1 - x0).max(y1 - y0) + 1;
        // A level where the rectangle covers at most 3×3 texels.
        let mut l = 0usize;
        while l + 1 < self.levels.len() && (span >> l) > 2 {
            l += 1;
        }
        let (w, h, d) = &self.levels[l];
        let mut m = f32::INFINITY;
        for ty in (y0 >> l)..=((y1 >> l).min(h - 1)) {
            for tx in (x0 >> l)..=((x1 >> l).min(w - 1)) {
                m = m.min(d[(ty * w + tx) as usize]);
            }
        }
        m
    }
}

/// Whether an instance with world bounds `[min, max]` is hidden behind `pyramid`
/// (a `size` image seen through `clip_from_world`): its nearest corner lies behind
/// the farthest depth over every pixel its projection could touch.
pub fn occluded(
    pyramid: &DepthPyramid,
    size: (u32, u32),
    clip_from_world: &Mat4,
    min: Vec3,
    max: Vec3,
) -> bool {
    let (w, h) = (size.0 as f32, size.1 as f32);
    let (mut x0, mut y0, mut x1, mut y1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
    let mut nearest = f32::MIN;
    for k in 0..8 {
        let p = Vec3::new(
            if k & 1 == 0 { min.x } else { max.x },
            if k & 2 == 0 { min.y } else { max.y },
            if k & 4 == 0 { min.z } else { max.z },
        );
        let c: Vec4 = *clip_from_world * p.extend(1.0);
        // A corner at or behind the eye: its projection is unbounded.
        if !(c.w > 1e-4) || !c.is_finite() {
            return false;
        }
        let (x, y, z) = (c.x / c.w, c.y / c.w, c.z / c.w);
        let (px, py) = ((x * 0.5 + 0.5) * w, (0.5 - y * 0.5) * h);
        x0 = x0.min(px);
        x1 = x1.max(px);
        y0 = y0.min(py);
        y1 = y1.max(py);
        nearest = nearest.max(z);
    }
    if x1 < 0.0 || y1 < 0.0 || x0 > w || y0 > h {
        return false; // off screen: the frustum's business, not this test's
    }
    // Every pixel whose centre the projection may cover, one more each side.
    let clamp = |v: f32, n: u32| (v.floor() as i64).clamp(0, n as i64 - 1) as u32;
    let (ix0, iy0) = (clamp(x0 - 1.0, size.0), clamp(y0 - 1.0, size.1));
    let (ix1, iy1) = (clamp(x1 + 1.0, size.0), clamp(y1 + 1.0, size.1));
    let farthest = pyramid.farthest(ix0, iy0, ix1, iy1);
    nearest * (1.0 + DEPTH_MARGIN) < farthest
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

/// The per-view state behind [`GeometryStats`]: last levels and the depth read back.
#[derive(Debug, Default)]
pub struct ViewGeometry {
    /// Per frame instance: its level last frame (`u8::MAX`: not drawn).
    levels: Vec<u8>,
    levels_for: Option<(usize, usize)>,
    readback: Option<Readback>,
    pyramid: Option<(Key, DepthPyramid)>,
    last_key: Option<Key>,
    /// The buffer this frame's G-buffer depth is copied to, with its row pitch.
    pub copy_to: Option<(wgpu::Buffer, u32)>,
    requested: Option<Key>,
}

impl ViewGeometry {
    /// Chooses the levels, tests occlusion and fills `scene`'s G-buffer draw list.
    pub fn select(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        frame: &FrameData,
        scene: &mut SceneGpu,
    ) -> GeometryStats {
        let g = frame.view.settings.geometry;
        let mut stats = GeometryStats {
            lod: g.lod && g.force_lod.is_none(),
            lod_error_px: g.lod_error_px,
            forced_lod: g.force_lod,
            occlusion: g.occlusion,
            ..Default::default()
        };
        self.copy_to = None;
        let started = std::time::Instant::now();
        self.resolve_readback(device);
        stats.pyramid_ms = started.elapsed().as_secs_f64() * 1e3;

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
                    let m = inst.world;
                    let scale = m
                        .x_axis
                        .truncate()
                        .length()
                        .max(m.y_axis.truncate().length())
                        .max(m.z_axis.truncate().length());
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
        let key = Key {
            clip_from_world: (view.clip_from_view * view.view_from_world)
                .to_cols_array()
                .map(f32::to_bits),
            size: (view.width, view.height),
            instances_generation: frame.instances_generation,
            instances: frame.instances.len(),
            visible: (Arc::as_ptr(&frame.visible) as usize, frame.visible.len()),
            assets: Arc::as_ptr(&frame.assets) as usize,
            lightmaps: frame.lightmaps.as_ref().map(|l| l.generation),
            levels: slots.iter().map(|s| s.1).collect(),
        };
        let mut culled = vec![false; slots.len()];
        if !g.occlusion {
            stats.occlusion_reason = Some("occlusion culling is off".into());
        } else {
            match &self.pyramid {
                None => {
                    stats.occlusion_reason = Some(
                        "no depth of an earlier frame of this view and scene (first frame, \
                         or the one before it changed)"
                            .into(),
                    )
                }
                Some((k, _)) if *k != key => {
                    stats.occlusion_reason = Some(match k {
                        k if k.clip_from_world != key.clip_from_world || k.size != key.size => {
                            "the camera moved since the depth was drawn: everything is drawn"
                        }
                        k if k.levels != key.levels => {
                            "levels of detail changed since the depth was drawn: everything is drawn"
                        }
                        _ => "the instances changed since the depth was drawn: everything is drawn",
                    }
                    .into())
                }
                Some((_, pyramid)) => {
                    let clip_from_world = view.clip_from_view * view.view_from_world;
                    for (n, &(slot, _)) in slots.iter().enumerate() {
                        let i = scene.slot_instances[slot as usize];
                        let b = &frame.instances[i as usize].bounds;
                        stats.occlusion_tested += 1;
                        if occluded(pyramid, key.size, &clip_from_world, b.min, b.max) {
                            culled[n] = true;
                            stats.occlusion_culled += 1;
                        }
                    }
                }
            }
        }
        // The G-buffer's own list: grouped by draw and level, culled instances left out.
        let reduced = stats.occlusion_culled > 0 || slots.iter().any(|s| s.1 != 0);
        let levels = scene.meshes.iter().map(|m| m.lods.len()).max().unwrap_or(1);
        stats.instances_per_level = vec![0; levels];
        stats.triangles_per_level = vec![0; levels];
        scene.gbuffer_draws.clear();
        let mut data = Vec::new();
        let mut n = 0usize;
        for d in &scene.draws {
            let mesh = &scene.meshes[d.mesh as usize];
            let run = &slots[n..n + d.instance_count as usize];
            let run_culled = &culled[n..n + d.instance_count as usize];
            n += d.instance_count as usize;
            stats.full_triangles += d.instance_count as u64 * mesh.lods[0].1 as u64 / 3;
            for level in 0..mesh.lods.len() as u8 {
                let first = data.len() as u32;
                for (&(slot, l), &c) in run.iter().zip(run_culled) {
                    if l == level && !c {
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
                scene.gbuffer_draws.push(Draw {
                    lod: level as u32,
                    first_instance: first,
                    instance_count: count,
                    ..*d
                });
            }
        }
        scene.gbuffer_reduced = reduced;
        if reduced {
            if data.is_empty() {
                data.push(bytemuck::Zeroable::zeroed());
            }
            scene
                .gbuffer_instances
                .write(device, queue, bytemuck::cast_slice(&data));
        }
        // Copy this frame's depth out when the next frame may match it: the first frame,
        // or a frame like the one before (a moving camera skips the copy).
        if g.occlusion && self.last_key.as_ref().is_none_or(|k| *k == key) {
            let (w, h) = (view.width.max(1), view.height.max(1));
            let row_bytes = (w * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
                * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
            if self.readback.as_ref().is_none_or(|r| r.size != (w, h)) {
                self.readback = Some(Readback {
                    buffer: device.create_buffer(&wgpu::BufferDescriptor {
                        label: Some("occlusion depth readback"),
                        size: (row_bytes * h) as u64,
                        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                        mapped_at_creation: false,
                    }),
                    size: (w, h),
                    row_bytes,
                    pending: None,
                });
            }
            let r = self.readback.as_ref().expect("created above");
            self.copy_to = Some((r.buffer.clone(), r.row_bytes));
            self.requested = Some(key.clone());
            stats.depth_copied = true;
        }
        self.last_key = Some(key);
        stats
    }

    /// After the frame's submission: maps the depth the G-buffer pass copied out.
    pub fn submitted(&mut self, index: &wgpu::SubmissionIndex) {
        let (Some(key), Some(r)) = (self.requested.take(), self.readback.as_mut()) else {
            return;
        };
        if self.copy_to.take().is_none() {
            return;
        }
        let done = Arc::new(AtomicBool::new(false));
        let flag = done.clone();
        r.buffer
            .slice(..)
            .map_async(wgpu::MapMode::Read, move |res| {
                flag.store(res.is_ok(), Ordering::Release)
            });
        r.pending = Some((key, index.clone(), done));
    }

    /// Waits for the depth copied out by an earlier frame and reduces it to the pyramid.
    fn resolve_readback(&mut self, device: &wgpu::Device) {
        let Some(r) = self.readback.as_mut() else {
            return;
        };
        let Some((key, index, done)) = r.pending.take() else {
            return;
        };
        let _ = device.poll(wgpu::PollType::Wait {
            submission_index: Some(index),
            timeout: None,
        });
        if !done.load(Ordering::Acquire) {
            self.pyramid = None;
            r.buffer.unmap();
            return;
        }
        let (w, h) = r.size;
        let mut depth = Vec::with_capacity((w * h) as usize);
        if let Ok(bytes) = r.buffer.slice(..).get_mapped_range() {
            for y in 0..h {
                let row = &bytes[(y * r.row_bytes) as usize..][..(w * 4) as usize];
                depth.extend(
                    row.chunks_exact(4)
                        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])),
                );
            }
        }
        r.buffer.unmap();
        if depth.len() != (w * h) as usize {
            self.pyramid = None;
            return;
        }
        self.pyramid = Some((key, DepthPyramid::new(w, h, depth)));
    }
}
