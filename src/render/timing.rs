//! GPU pass timings from timestamp queries.

const MAX_PASSES: u32 = 32;

/// Hands out timestamp slots for passes and reads them back after the frame.
#[derive(Debug)]
pub struct GpuTimer {
    query_set: Option<wgpu::QuerySet>,
    resolve: Option<wgpu::Buffer>,
    readback: Option<wgpu::Buffer>,
    period_ns: f32,
    used: u32,
}

impl GpuTimer {
    pub fn new(ctx: &super::GpuContext) -> GpuTimer {
        if !ctx.timestamps {
            return GpuTimer {
                query_set: None,
                resolve: None,
                readback: None,
                period_ns: 1.0,
                used: 0,
            };
        }
        let device = &ctx.device;
        let size = (MAX_PASSES * 2) as u64 * 8;
        GpuTimer {
            query_set: Some(device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("pass timestamps"),
                ty: wgpu::QueryType::Timestamp,
                count: MAX_PASSES * 2,
            })),
            resolve: Some(device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("timestamp resolve"),
                size,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            })),
            readback: Some(device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("timestamp readback"),
                size,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })),
            period_ns: ctx.queue.get_timestamp_period(),
            used: 0,
        }
    }

    pub fn begin_frame(&mut self) {
        self.used = 0;
    }

    /// Timestamp writes for the next pass, and the slot to look its time up by.
    pub fn pass_writes(&mut self) -> (Option<wgpu::RenderPassTimestampWrites<'_>>, Option<u32>) {
        match &self.query_set {
            Some(qs) if self.used < MAX_PASSES => {
                let slot = self.used;
                self.used += 1;
                (
                    Some(wgpu::RenderPassTimestampWrites {
                        query_set: qs,
                        beginning_of_pass_write_index: Some(slot * 2),
                        end_of_pass_write_index: Some(slot * 2 + 1),
                    }),
                    Some(slot),
                )
            }
            _ => (None, None),
        }
    }

    /// One slot spanning several passes: the query set and the slot, whose timestamp
    /// indices are `2 slot` (written at the first pass's start) and `2 slot + 1` (at the
    /// last pass's end).
    pub fn span_slot(&mut self) -> Option<(&wgpu::QuerySet, u32)> {
        match &self.query_set {
            Some(qs) if self.used < MAX_PASSES => {
                let slot = self.used;
                self.used += 1;
                Some((qs, slot))
            }
            _ => None,
        }
    }

    /// As [`Self::pass_writes`], for a compute pass.
    pub fn compute_pass_writes(
        &mut self,
    ) -> (Option<wgpu::ComputePassTimestampWrites<'_>>, Option<u32>) {
        match &self.query_set {
            Some(qs) if self.used < MAX_PASSES => {
                let slot = self.used;
                self.used += 1;
                (
                    Some(wgpu::ComputePassTimestampWrites {
                        query_set: qs,
                        beginning_of_pass_write_index: Some(slot * 2),
                        end_of_pass_write_index: Some(slot * 2 + 1),
                    }),
                    Some(slot),
                )
            }
            _ => (None, None),
        }
    }

    pub fn resolve(&self, encoder: &mut wgpu::CommandEncoder) {
        if let (Some(qs), Some(resolve), Some(readback)) =
            (&self.query_set, &self.resolve, &self.readback)
        {
            if self.used > 0 {
                encoder.resolve_query_set(qs, 0..self.used * 2, resolve, 0);
                encoder.copy_buffer_to_buffer(resolve, 0, readback, 0, self.used as u64 * 16);
            }
        }
    }

    /// Per-slot milliseconds; call after the frame's submission completed.
    pub fn read(&self, device: &wgpu::Device) -> Vec<f64> {
        let Some(readback) = &self.readback else {
            return Vec::new();
        };
        if self.used == 0 {
            return Vec::new();
        }
        let slice = readback.slice(0..self.used as u64 * 16);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        if device.poll(wgpu::PollType::wait_indefinitely()).is_err() {
            return Vec::new();
        }
        let ms = match slice.get_mapped_range() {
            Ok(data) => {
                let ticks: &[u64] = bytemuck::cast_slice(&data);
                ticks
                    .chunks_exact(2)
                    .map(|t| t[1].saturating_sub(t[0]) as f64 * self.period_ns as f64 / 1.0e6)
                    .collect()
            }
            Err(_) => Vec::new(),
        };
        readback.unmap();
        ms
    }
}
