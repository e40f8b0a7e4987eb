//! Light-evaluation counters written by the lighting shaders' `COUNT` variants:
//! two 64-bit sums (evaluated, useful) kept as lo/hi `u32` pairs.

#[derive(Debug)]
pub struct LightCounters {
    pub buffer: wgpu::Buffer,
    readback: wgpu::Buffer,
}

const SIZE: u64 = 16;

impl LightCounters {
    pub fn new(device: &wgpu::Device) -> LightCounters {
        LightCounters {
            buffer: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("light counters"),
                size: SIZE,
                usage: wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::COPY_DST
                    | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            }),
            readback: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("light counters readback"),
                size: SIZE,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
        }
    }

    pub fn clear(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.clear_buffer(&self.buffer, 0, None);
    }

    pub fn copy_out(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.copy_buffer_to_buffer(&self.buffer, 0, &self.readback, 0, SIZE);
    }

    /// (evaluated, useful) after the frame's submission completed.
    pub fn read(&self, device: &wgpu::Device) -> Option<(u64, u64)> {
        let slice = self.readback.slice(..);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        device.poll(wgpu::PollType::wait_indefinitely()).ok()?;
        let v = {
            let data = slice.get_mapped_range().ok()?;
            let w: &[u32] = bytemuck::cast_slice(&data);
            (
                w[0] as u64 | (w[1] as u64) << 32,
                w[2] as u64 | (w[3] as u64) << 32,
            )
        };
        self.readback.unmap();
        Some(v)
    }
}
