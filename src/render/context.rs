//! The wgpu instance, adapter, device and queue, created headless or for a window.

use std::sync::Arc;

/// Why no GPU device could be created.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error(
        "no Vulkan/Metal/DX12 adapter found ({0}); on Linux without a GPU install Mesa's software driver: apt-get install mesa-vulkan-drivers"
    )]
    NoAdapter(String),
    /// Only an OpenGL adapter was found: its shading language lacks what the passes
    /// use (loads from depth textures, storage buffers in fragment shaders).
    #[error(
        "only an OpenGL adapter was found (`{0}`), and lamplight needs Vulkan, Metal or DX12; on Linux without a GPU install Mesa's software driver: apt-get install mesa-vulkan-drivers"
    )]
    OpenGlOnly(String),
    #[error("the adapter `{adapter}` refused a device: {source}")]
    Device {
        adapter: String,
        source: wgpu::RequestDeviceError,
    },
    #[error("could not create a window surface: {0}")]
    Surface(#[from] wgpu::CreateSurfaceError),
    #[error("GPU readback failed: {0}")]
    Readback(String),
}

/// A GPU error that wgpu reported instead of returning it: validation, out of memory.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GpuFault {
    pub out_of_memory: bool,
    pub message: String,
}

/// Errors the device reported since they were last taken. wgpu's default handler
/// panics; this one records, and the renderer turns what it finds into a
/// [`crate::render::RenderError`].
#[derive(Debug, Default)]
pub struct ErrorSink(
    std::sync::Mutex<Vec<GpuFault>>,
    std::sync::Mutex<Option<String>>,
);

impl ErrorSink {
    /// Why the device was lost, once it has been.
    pub fn lost(&self) -> Option<String> {
        self.1.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }

    pub fn push(&self, fault: GpuFault) {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).push(fault);
    }

    pub fn take(&self) -> Vec<GpuFault> {
        std::mem::take(&mut *self.0.lock().unwrap_or_else(|e| e.into_inner()))
    }
}

/// Shared GPU handles. Cheap to clone.
#[derive(Clone, Debug)]
pub struct GpuContext {
    pub instance: wgpu::Instance,
    pub adapter: wgpu::Adapter,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    /// Whether timestamp queries are available (per-pass GPU timings).
    pub timestamps: bool,
    /// Additive blending into `Rgba32Float` (deferred-volumes accumulates in it).
    pub float32_blendable: bool,
    /// Whether the process's allocator was told to keep freed memory mapped, as it is
    /// for CPU adapters: see [`retain_freed_memory`].
    pub retains_freed_memory: bool,
    /// What the device reported and nobody has taken yet.
    pub errors: Arc<ErrorSink>,
}

/// Tells glibc's allocator to keep freed memory instead of handing it back to the
/// kernel (a trim threshold of 1 GiB; blocks up to 32 MiB from the heap rather than
/// their own mappings). A software Vulkan driver (Mesa's lavapipe) allocates and
/// frees its binned scene, tens of MiB, every frame; with glibc's defaults each free
/// returns the pages and each frame faults them back in, zero-filled: about 21 MiB and
/// 5,000 page faults per 720p arena frame, a fifth of its time (BENCHMARKS.md). Process-
/// wide and harmless elsewhere, but only applied for CPU adapters. Returns whether it
/// applied (glibc on Linux only).
pub fn retain_freed_memory() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only changes allocator parameters; it takes the arena lock.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20) == 1
                && libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 30) == 1
        }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}

impl GpuContext {
    /// A device without a surface, for offscreen rendering and tests.
    pub fn headless() -> Result<GpuContext, GpuError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        pollster::block_on(Self::with_instance(instance, None))
    }

    /// A device able to present to `surface` (created from the same instance).
    pub async fn with_instance(
        instance: wgpu::Instance,
        surface: Option<&wgpu::Surface<'_>>,
    ) -> Result<GpuContext, GpuError> {
        let adapter = instance
            .request_adapter(&wgpu::RequestAdapterOptions {
                power_preference: wgpu::PowerPreference::HighPerformance,
                force_fallback_adapter: false,
                compatible_surface: surface,
                apply_limit_buckets: false,
            })
            .await
            .map_err(|e| GpuError::NoAdapter(e.to_string()))?;
        if adapter.get_info().backend == wgpu::Backend::Gl {
            return Err(GpuError::OpenGlOnly(adapter.get_info().name));
        }
        let timestamps = adapter.features().contains(
            wgpu::Features::TIMESTAMP_QUERY | wgpu::Features::TIMESTAMP_QUERY_INSIDE_ENCODERS,
        );
        let mut required_features = wgpu::Features::empty();
        if timestamps {
            required_features |=
                wgpu::Features::TIMESTAMP_QUERY | wgpu::Features::TIMESTAMP_QUERY_INSIDE_ENCODERS;
        }
        let float32_blendable = adapter
            .features()
            .contains(wgpu::Features::FLOAT32_BLENDABLE);
        if float32_blendable {
            required_features |= wgpu::Features::FLOAT32_BLENDABLE;
        }
        // Occlusion culling's indirect draws start at each instance's own slot.
        if adapter
            .features()
            .contains(wgpu::Features::INDIRECT_FIRST_INSTANCE)
        {
            required_features |= wgpu::Features::INDIRECT_FIRST_INSTANCE;
        }
        // Forward passes force the depth test ahead of their counting fragment shaders.
        if adapter
            .features()
            .contains(wgpu::Features::SHADER_EARLY_DEPTH_TEST)
        {
            required_features |= wgpu::Features::SHADER_EARLY_DEPTH_TEST;
        }
        let retains_freed_memory =
            adapter.get_info().device_type == wgpu::DeviceType::Cpu && retain_freed_memory();
        let mut limits = wgpu::Limits::default().using_resolution(adapter.limits());
        // The uniform shadow tables (`SHADOW_UBO`) bind a few uniform buffers more than
        // the default allows, where the adapter can (lavapipe: 15).
        limits.max_uniform_buffers_per_shader_stage = adapter
            .limits()
            .max_uniform_buffers_per_shader_stage
            .min(crate::render::passes::UNIFORM_BUFFERS_WITH_SHADOW_TABLES)
            .max(limits.max_uniform_buffers_per_shader_stage);
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("lamplight"),
                required_features,
                required_limits: limits,
                ..Default::default()
            })
            .await
            .map_err(|source| GpuError::Device {
                adapter: adapter.get_info().name,
                source,
            })?;
        let errors = Arc::new(ErrorSink::default());
        let sink = errors.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            sink.push(GpuFault {
                out_of_memory: matches!(e, wgpu::Error::OutOfMemory { .. }),
                message: error_chain(&e),
            })
        }));
        let sink = errors.clone();
        device.set_device_lost_callback(move |reason, message| {
            *sink.1.lock().unwrap_or_else(|e| e.into_inner()) =
                Some(format!("{reason:?}: {message}"));
        });
        Ok(GpuContext {
            errors,
            instance,
            adapter,
            device,
            queue,
            timestamps,
            float32_blendable,
            retains_freed_memory,
        })
    }

    /// Whether the adapter is a CPU (software) driver such as lavapipe.
    pub fn is_cpu(&self) -> bool {
        self.adapter.get_info().device_type == wgpu::DeviceType::Cpu
    }

    /// "name (backend, device type)" for stats.
    pub fn adapter_name(&self) -> String {
        let i = self.adapter.get_info();
        format!("{} ({:?}, {:?})", i.name, i.backend, i.device_type)
    }

    /// Blocks until all submitted work has finished.
    pub fn wait_idle(&self) {
        let _ = self.device.poll(wgpu::PollType::wait_indefinitely());
    }
}

/// A shared context handle for owners that outlive borrow scopes.
pub type SharedGpu = Arc<GpuContext>;

/// An error and its sources, one line.
fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut source = e.source();
    while let Some(inner) = source {
        let text = inner.to_string();
        if !s.contains(&text) {
            s.push_str(": ");
            s.push_str(&text);
        }
        source = inner.source();
    }
    s.lines().map(str::trim).collect::<Vec<_>>().join(" ")
}
