//! GPU pass timings from timestamp queries, keyed by pass name, read back through a
//! ring of buffers so that a frame need not wait for its own timings.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

const MAX_PASSES: u32 = 32;
/// Readback buffers: with `RING` of them the CPU records at most `RING - 1` frames
/// ahead of the oldest one whose timings are still unread.
pub const RING: usize = 3;

/// Named GPU times of one frame, in milliseconds.
pub type PassTimes = Vec<(&'static str, f64)>;

/// The GPU times of frame number `frame` (counted by this timer from 0).
#[derive(Clone, Debug, Default)]
pub struct FrameTimes {
    pub frame: u64,
    pub passes: PassTimes,
}

#[derive(Debug)]
struct Readback {
    buffer: wgpu::Buffer,
    /// The pass names of the frame this buffer holds, by slot.
    names: Vec<&'static str>,
    frame: u64,
    /// Set by the map callback.
    mapped: Arc<AtomicBool>,
    pending: bool,
}

/// Hands out timestamp slots for passes by name and reads them back after the frame.
#[derive(Debug)]
pub struct GpuTimer {
    query_set: Option<wgpu::QuerySet>,
    resolve: Option<wgpu::Buffer>,
    ring: Vec<Readback>,
    current: usize,
    period_ns: f32,
    names: Vec<&'static str>,
    /// Frames begun so far.
    frame: u64,
}

impl GpuTimer {
    pub fn new(ctx: &super::GpuContext) -> GpuTimer {
        let mut timer = GpuTimer {
            query_set: None,
            resolve: None,
            ring: Vec::new(),
            current: 0,
            period_ns: 1.0,
            names: Vec::new(),
            frame: 0,
        };
        if !ctx.timestamps {
            return timer;
        }
        let device = &ctx.device;
        let size = (MAX_PASSES * 2) as u64 * 8;
        timer.query_set = Some(device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("pass timestamps"),
            ty: wgpu::QueryType::Timestamp,
            count: MAX_PASSES * 2,
        }));
        timer.resolve = Some(device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("timestamp resolve"),
            size,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        }));
        timer.ring = (0..RING)
            .map(|_| Readback {
                buffer: device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("timestamp readback"),
                    size,
                    usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                }),
                names: Vec::new(),
                frame: 0,
                mapped: Arc::new(AtomicBool::new(false)),
                pending: false,
            })
            .collect();
        timer.period_ns = ctx.queue.get_timestamp_period();
        timer
    }

    /// Starts a frame. When the ring buffer it will use still holds unread timings of
    /// an older frame, waits for that frame and returns its times.
    pub fn begin_frame(&mut self, device: &wgpu::Device) -> Option<FrameTimes> {
        self.names.clear();
        self.frame += 1;
        let slot = self.ring.get(self.current)?;
        if !slot.pending {
            return None;
        }
        while !slot.mapped.load(Ordering::Acquire) {
            if device.poll(wgpu::PollType::wait_indefinitely()).is_err() {
                break;
            }
        }
        self.take(self.current)
    }

    fn next_slot(&mut self, name: &'static str) -> Option<(&wgpu::QuerySet, u32)> {
        match &self.query_set {
            Some(qs) if (self.names.len() as u32) < MAX_PASSES => {
                self.names.push(name);
                Some((qs, self.names.len() as u32 - 1))
            }
            _ => None,
        }
    }

    /// Timestamp writes that time a render pass under `name`.
    pub fn pass_writes(
        &mut self,
        name: &'static str,
    ) -> Option<wgpu::RenderPassTimestampWrites<'_>> {
        self.next_slot(name)
            .map(|(qs, slot)| wgpu::RenderPassTimestampWrites {
                query_set: qs,
                beginning_of_pass_write_index: Some(slot * 2),
                end_of_pass_write_index: Some(slot * 2 + 1),
            })
    }

    /// As [`Self::pass_writes`], for a compute pass.
    pub fn compute_pass_writes(
        &mut self,
        name: &'static str,
    ) -> Option<wgpu::ComputePassTimestampWrites<'_>> {
        self.next_slot(name)
            .map(|(qs, slot)| wgpu::ComputePassTimestampWrites {
                query_set: qs,
                beginning_of_pass_write_index: Some(slot * 2),
                end_of_pass_write_index: Some(slot * 2 + 1),
            })
    }

    /// One slot spanning several passes, timed under `name`: the query set and the
    /// slot, whose timestamp indices are `2 slot` (written at the first pass's start)
    /// and `2 slot + 1` (at the last pass's end).
    pub fn span_slot(&mut self, name: &'static str) -> Option<(&wgpu::QuerySet, u32)> {
        self.next_slot(name)
    }

    /// The number of the frame being recorded.
    pub fn frame(&self) -> u64 {
        self.frame.saturating_sub(1)
    }

    pub fn resolve(&mut self, encoder: &mut wgpu::CommandEncoder) {
        let used = self.names.len() as u32;
        if let (Some(qs), Some(resolve), Some(slot)) = (
            &self.query_set,
            &self.resolve,
            self.ring.get_mut(self.current),
        ) {
            if used > 0 {
                encoder.resolve_query_set(qs, 0..used * 2, resolve, 0);
                encoder.copy_buffer_to_buffer(resolve, 0, &slot.buffer, 0, used as u64 * 16);
            }
            slot.names = std::mem::take(&mut self.names);
            slot.frame = self.frame - 1;
        }
    }

    /// After the frame's submission: with `wait`, blocks until it is done and returns
    /// its times; otherwise starts mapping its buffer and returns the times of the
    /// newest older frame that has finished since (a frame or two late), if any.
    pub fn end_frame(&mut self, device: &wgpu::Device, wait: bool) -> Option<FrameTimes> {
        let n = self.ring.len();
        if n == 0 {
            return None;
        }
        let cur = self.current;
        self.current = (cur + 1) % n;
        let slot = &mut self.ring[cur];
        if slot.names.is_empty() {
            return None;
        }
        let mapped = Arc::new(AtomicBool::new(false));
        slot.mapped = mapped.clone();
        slot.pending = true;
        slot.buffer
            .slice(0..slot.names.len() as u64 * 16)
            .map_async(wgpu::MapMode::Read, move |_| {
                mapped.store(true, Ordering::Release)
            });
        if wait {
            let _ = device.poll(wgpu::PollType::wait_indefinitely());
            return self.take(cur);
        }
        let _ = device.poll(wgpu::PollType::Poll);
        // Oldest first, so the newest finished frame's times are the ones returned.
        let mut newest = None;
        for k in 1..n {
            let i = (cur + k) % n;
            if self.ring[i].pending && self.ring[i].mapped.load(Ordering::Acquire) {
                newest = self.take(i).or(newest);
            }
        }
        newest
    }

    fn take(&mut self, i: usize) -> Option<FrameTimes> {
        let slot = &mut self.ring[i];
        slot.pending = false;
        let len = slot.names.len() as u64 * 16;
        let frame = slot.frame;
        let times = match slot.buffer.slice(0..len).get_mapped_range() {
            Ok(data) => {
                let ticks: &[u64] = bytemuck::cast_slice(&data);
                let period = self.period_ns as f64;
                Some(FrameTimes {
                    frame,
                    passes: ticks
                        .chunks_exact(2)
                        .zip(&slot.names)
                        .map(|(t, name)| (*name, t[1].saturating_sub(t[0]) as f64 * period / 1.0e6))
                        .collect(),
                })
            }
            Err(_) => None,
        };
        slot.buffer.unmap();
        times
    }
}
