//! Light-evaluation counters written by the lighting shaders' `COUNT` variants:
//! two 64-bit sums (evaluated, useful) kept as lo/hi `u32` pairs, for the opaque
//! lighting and then for the transparency pass.

#[derive(Debug)]
pub struct LightCounters {
    pub buffer: wgpu::Buffer,
    readback: wgpu::Buffer,
}

const SIZE: u64 = 32;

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

    /// (evaluated, useful) of the opaque lighting after the frame's submission completed.
    pub fn read(&self, device: &wgpu::Device) -> Option<(u64, u64)> {
        self.read_all(device).map(|c| c[0])
    }

    /// (evaluated, useful) of the opaque lighting, then of the transparency pass.
    pub fn read_all(&self, device: &wgpu::Device) -> Option<[(u64, u64); 2]> {
        let slice = self.readback.slice(..);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        device.poll(wgpu::PollType::wait_indefinitely()).ok()?;
        let v = {
            let data = slice.get_mapped_range().ok()?;
            let w: &[u32] = bytemuck::cast_slice(&data);
            let pair = |k: usize| w[k] as u64 | (w[k + 1] as u64) << 32;
            [(pair(0), pair(2)), (pair(4), pair(6))]
        };
        self.readback.unmap();
        Some(v)
    }
}
