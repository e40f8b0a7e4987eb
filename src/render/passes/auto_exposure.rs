//! Auto exposure: meters the HDR image on the GPU (`shaders/tonemap/auto_exposure.wgsl`,
//! the geometric mean luminance and the EV100 that maps it to the key value, see
//! [`AutoExposure`]) and copies the resulting multiplier into the view uniform, so the
//! tonemap pass of the same frame uses it. The state (the adapted EV100) stays on the
//! GPU between a view's frames; the renderer reads it back for the stats when the
//! frame waits for the GPU.

use crate::frame::{AutoExposure, Exposure};
use crate::render::gpu_types::ViewUniform;
use crate::render::graph::pass::{FramePlan, Pass, PassContext};
use crate::render::graph::{PassDecl, Resource};
use crate::render::shader_lib::ShaderVariant;
use bytemuck::{Pod, Zeroable};
use std::time::Instant;

pub const VARIANT: ShaderVariant = ShaderVariant::new("tonemap/auto_exposure.wgsl", &[]);

/// `Params` in the shader.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct Params {
    key: f32,
    min_ev100: f32,
    max_ev100: f32,
    dt: f32,
    speed_up: f32,
    speed_down: f32,
    reset: u32,
    min_luminance: f32,
}

/// `State` in the shader: 4 f32s.
const STATE_BYTES: u64 = 16;

/// A view's auto-exposure buffers and adaptation clock.
#[derive(Debug)]
pub struct ExposureState {
    params: wgpu::Buffer,
    state: wgpu::Buffer,
    readback: wgpu::Buffer,
    /// Per-block partial sums (8×8 pixels each), for the block count it was made for.
    partials: Option<(u64, wgpu::Buffer)>,
    /// When this view last ran auto exposure (None: the next frame resets).
    last: Option<Instant>,
    /// The last EV100 read back.
    pub(crate) ev100: Option<f32>,
    /// This frame ran the pass (so a read-back is due).
    pub(crate) pending: bool,
}

impl ExposureState {
    pub fn new(device: &wgpu::Device) -> ExposureState {
        let buf = |label, size, usage| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage,
                mapped_at_creation: false,
            })
        };
        use wgpu::BufferUsages as U;
        ExposureState {
            params: buf(
                "auto exposure params",
                size_of::<Params>() as u64,
                U::UNIFORM | U::COPY_DST,
            ),
            state: buf("auto exposure state", STATE_BYTES, U::STORAGE | U::COPY_SRC),
            readback: buf(
                "auto exposure readback",
                STATE_BYTES,
                U::MAP_READ | U::COPY_DST,
            ),
            partials: None,
            last: None,
            ev100: None,
            pending: false,
        }
    }

    /// Forgets the adapted exposure: the next frame takes its own metering as is.
    pub fn reset(&mut self) {
        self.last = None;
    }

    /// Writes this frame's parameters (the time since the view's last auto frame) and
    /// sizes the tile buffer for a `width`×`height` image.
    pub(crate) fn begin(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        a: &AutoExposure,
        (width, height): (u32, u32),
    ) {
        let b = blocks(width, height);
        let n = b.0 as u64 * b.1 as u64;
        if self.partials.as_ref().is_none_or(|(m, _)| *m != n) {
            let buffer = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("auto exposure tiles"),
                size: n.max(1) * 8,
                usage: wgpu::BufferUsages::STORAGE,
                mapped_at_creation: false,
            });
            self.partials = Some((n, buffer));
        }
        let now = Instant::now();
        let (dt, reset) = match self.last {
            Some(t) => ((now - t).as_secs_f32(), 0),
            None => (0.0, 1),
        };
        self.last = Some(now);
        let p = Params {
            key: a.key,
            min_ev100: a.min_ev100,
            max_ev100: a.max_ev100,
            dt,
            speed_up: a.speed_up,
            speed_down: a.speed_down,
            reset,
            min_luminance: AutoExposure::MIN_LUMINANCE,
        };
        queue.write_buffer(&self.params, 0, bytemuck::bytes_of(&p));
    }

    /// After the frame's GPU work finished: the EV100 it used.
    pub(crate) fn read(&mut self, device: &wgpu::Device) -> Option<f32> {
        if !std::mem::take(&mut self.pending) {
            return self.ev100;
        }
        let slice = self.readback.slice(..);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        let _ = device.poll(wgpu::PollType::Wait {
            submission_index: None,
            timeout: None,
        });
        let ev = match slice.get_mapped_range() {
            Ok(data) => bytemuck::cast_slice::<u8, f32>(&data)[0],
            Err(_) => f32::NAN,
        };
        self.readback.unmap();
        self.ev100 = ev.is_finite().then_some(ev);
        self.ev100
    }
}

/// 8×8-pixel blocks of the first pass (one invocation, one partial each).
fn blocks(width: u32, height: u32) -> (u32, u32) {
    (width.div_ceil(8).max(1), height.div_ceil(8).max(1))
}

/// Why auto exposure does not run in `plan`'s frame, if it does not. The tonemap pass
/// reads [`Resource::EXPOSURE`] exactly when this is `None`.
pub(crate) fn skip(plan: &FramePlan<'_>) -> Option<String> {
    plan.lit_skip()
        .or_else(|| match plan.frame.view.settings.exposure {
            Exposure::Auto(_) if plan.debug_view() != crate::frame::DebugView::Final => {
                Some("the light heat map is not exposed".into())
            }
            Exposure::Auto(_) => None,
            Exposure::Manual(m) => Some(format!("exposure is manual ({m})")),
            Exposure::Ev100(ev) => Some(format!("exposure is fixed at EV100 {ev}")),
        })
}

#[derive(Debug)]
pub struct AutoExposurePass {
    /// The per-block pass, then the final reduction.
    tiles: wgpu::ComputePipeline,
    reduce: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
}

impl AutoExposurePass {
    pub fn new(device: &wgpu::Device) -> AutoExposurePass {
        let compute = wgpu::ShaderStages::COMPUTE;
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("auto exposure"),
            entries: &[
                super::texture_entry(0, wgpu::TextureSampleType::Float { filterable: false }),
                super::uniform_entry(1),
                super::storage_rw_entry(2, compute),
                super::texture_entry(3, wgpu::TextureSampleType::Depth),
                super::storage_rw_entry(4, compute),
            ],
        });
        let module = crate::render::shader_lib::create_module(device, &VARIANT);
        let pipeline_layout = super::pipeline_layout(device, VARIANT.path, &[&layout]);
        let pipeline = |entry| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(VARIANT.path),
                layout: Some(&pipeline_layout),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        AutoExposurePass {
            tiles: pipeline("cs_tiles"),
            reduce: pipeline("cs"),
            layout,
        }
    }
}

impl Pass for AutoExposurePass {
    fn name(&self) -> &'static str {
        "auto_exposure"
    }

    fn declare(&self, plan: &FramePlan<'_>) -> PassDecl {
        PassDecl::new()
            .reads([Resource::HDR, Resource::DEPTH])
            .writes([Resource::EXPOSURE])
            .skip_if(skip(plan))
    }

    fn record(&mut self, cx: &mut PassContext<'_>) {
        let Some(state) = cx.exposure else {
            return;
        };
        let Some((_, partials)) = &state.partials else {
            return;
        };
        let group = cx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("auto exposure"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(&cx.targets.hdr().view),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: state.params.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: state.state.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: wgpu::BindingResource::TextureView(&cx.targets.depth.view),
                },
                wgpu::BindGroupEntry {
                    binding: 4,
                    resource: partials.as_entire_binding(),
                },
            ],
        });
        let ts = cx.timer.compute_pass_writes("auto_exposure");
        {
            let mut pass = cx.encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("auto exposure"),
                timestamp_writes: ts,
            });
            pass.set_bind_group(0, &group, &[]);
            let (bx, by) = blocks(cx.targets.width, cx.targets.height);
            pass.set_pipeline(&self.tiles);
            pass.dispatch_workgroups(bx.div_ceil(8), by.div_ceil(8), 1);
            pass.set_pipeline(&self.reduce);
            pass.dispatch_workgroups(1, 1, 1);
        }
        // The multiplier into `View::ambient_exposure.a`, before the tonemap reads it.
        let w = std::mem::offset_of!(ViewUniform, ambient_exposure) as u64 + 12;
        cx.encoder
            .copy_buffer_to_buffer(&state.state, 4, cx.view_buffer, w, 4);
        cx.encoder
            .copy_buffer_to_buffer(&state.state, 0, &state.readback, 0, STATE_BYTES);
    }
}
