//! Adapter/device/queue creation, the pipeline cache and the dispatch helper.

use std::collections::HashMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

use wgpu::util::DeviceExt;

use std::sync::Arc;

use super::GpuError;
use super::pool::{BufferPool, DeviceBuffer, PoolStats};
use super::shaders::Shader;

/// How to pick the adapter.
#[derive(Clone, Debug)]
pub struct GpuOptions {
    /// Power preference passed to the adapter request.
    pub power_preference: wgpu::PowerPreference,
    /// Ask for the fallback (software) adapter, for example lavapipe.
    pub force_fallback_adapter: bool,
    /// Budget in bytes of a convolution's im2col buffer: a batch is processed in
    /// chunks of as many images as fit (at least one; a single image must fit the
    /// device's binding limit). Default 256 MiB.
    pub im2col_budget_bytes: u64,
}

impl Default for GpuOptions {
    fn default() -> Self {
        GpuOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            im2col_budget_bytes: 256 << 20,
        }
    }
}

/// Key of the pipeline cache: shader file, entry point and override constants (the
/// constants as `(name, f64 bits)` so the key is `Eq + Hash`).
type PipelineKey = (&'static str, &'static str, Vec<(&'static str, u64)>);

struct CachedPipeline {
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
}

/// Host↔device traffic counted by a [`GpuContext`] since it was made
/// ([`GpuContext::transfers`]); subtract two readings for the traffic
/// between them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Transfers {
    /// Tensor uploads (`upload*`, `write`).
    pub uploads: u64,
    /// Bytes uploaded by them.
    pub upload_bytes: u64,
    /// Tensor read-backs (`download*`).
    pub downloads: u64,
    /// Bytes read back by them.
    pub download_bytes: u64,
    /// Kernel dispatches.
    pub dispatches: u64,
    /// Bytes of the kernels' parameter blocks (a uniform buffer of a few
    /// words per dispatch: sizes, strides, scalars), counted apart from
    /// the tensors' traffic.
    pub param_bytes: u64,
}

impl std::ops::Sub for Transfers {
    type Output = Transfers;
    fn sub(self, o: Transfers) -> Transfers {
        Transfers {
            uploads: self.uploads - o.uploads,
            upload_bytes: self.upload_bytes - o.upload_bytes,
            downloads: self.downloads - o.downloads,
            download_bytes: self.download_bytes - o.download_bytes,
            dispatches: self.dispatches - o.dispatches,
            param_bytes: self.param_bytes - o.param_bytes,
        }
    }
}

#[derive(Debug, Default)]
pub(crate) struct Counters {
    uploads: AtomicU64,
    upload_bytes: AtomicU64,
    downloads: AtomicU64,
    download_bytes: AtomicU64,
    dispatches: AtomicU64,
    param_bytes: AtomicU64,
}

impl Counters {
    pub(crate) fn upload(&self, bytes: u64) {
        self.uploads.fetch_add(1, Ordering::Relaxed);
        self.upload_bytes.fetch_add(bytes, Ordering::Relaxed);
    }
    pub(crate) fn download(&self, bytes: u64) {
        self.downloads.fetch_add(1, Ordering::Relaxed);
        self.download_bytes.fetch_add(bytes, Ordering::Relaxed);
    }
    fn dispatch(&self, param_bytes: u64) {
        self.dispatches.fetch_add(1, Ordering::Relaxed);
        self.param_bytes.fetch_add(param_bytes, Ordering::Relaxed);
    }
    fn read(&self) -> Transfers {
        Transfers {
            uploads: self.uploads.load(Ordering::Relaxed),
            upload_bytes: self.upload_bytes.load(Ordering::Relaxed),
            downloads: self.downloads.load(Ordering::Relaxed),
            download_bytes: self.download_bytes.load(Ordering::Relaxed),
            dispatches: self.dispatches.load(Ordering::Relaxed),
            param_bytes: self.param_bytes.load(Ordering::Relaxed),
        }
    }
}

/// A wgpu device and queue with a cache of compiled compute pipelines.
///
/// Create one per process (creating a device is slow) and share it by reference;
/// all methods take `&self`.
pub struct GpuContext {
    pub(crate) device: wgpu::Device,
    pub(crate) queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    limits: wgpu::Limits,
    im2col_budget_bytes: u64,
    modules: Mutex<HashMap<&'static str, wgpu::ShaderModule>>,
    pipelines: Mutex<HashMap<PipelineKey, std::sync::Arc<CachedPipeline>>>,
    /// A 16-byte storage buffer bound where a kernel's optional input is absent.
    pub(crate) dummy: DeviceBuffer,
    /// A storage buffer holding the f32 1.0 (the default upstream gradient).
    pub(crate) one: DeviceBuffer,
    pub(crate) pool: Arc<BufferPool>,
    pub(crate) counters: Counters,
}

impl std::fmt::Debug for GpuContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuContext")
            .field("adapter", &self.info.name)
            .field("backend", &self.info.backend)
            .field("device_type", &self.info.device_type)
            .finish_non_exhaustive()
    }
}

impl GpuContext {
    /// Creates a context on the default (high-performance) adapter.
    ///
    /// The instance honours wgpu's environment variables (`WGPU_BACKEND`,
    /// `WGPU_ADAPTER_NAME`, ...).
    pub fn new() -> Result<Self, GpuError> {
        Self::with_options(&GpuOptions::default())
    }

    /// Creates a context with explicit adapter options.
    pub fn with_options(options: &GpuOptions) -> Result<Self, GpuError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: options.power_preference,
            force_fallback_adapter: options.force_fallback_adapter,
            compatible_surface: None,
            ..Default::default()
        }))
        .map_err(|e| GpuError::NoAdapter(e.to_string()))?;
        let info = adapter.get_info();
        let adapter_limits = adapter.limits();
        // The kernels need 8 storage buffers in one stage (batch-norm backward), 256
        // invocations and 8 KiB of workgroup memory per workgroup (GEMM tiles).
        let needs: [(&str, u64, u64); 3] = [
            (
                "max_storage_buffers_per_shader_stage",
                8,
                u64::from(adapter_limits.max_storage_buffers_per_shader_stage),
            ),
            (
                "max_compute_invocations_per_workgroup",
                256,
                u64::from(adapter_limits.max_compute_invocations_per_workgroup),
            ),
            (
                "max_compute_workgroup_storage_size",
                8192,
                u64::from(adapter_limits.max_compute_workgroup_storage_size),
            ),
        ];
        for (limit, need, have) in needs {
            if have < need {
                return Err(GpuError::RequestDevice {
                    adapter: info.name.clone(),
                    message: format!("adapter limit {limit} is {have}, the kernels need {need}"),
                });
            }
        }
        // Ask for everything the adapter offers: the WebGPU defaults (128 MiB bindings)
        // are too small for the im2col buffers of full-width models.
        let required_limits = adapter_limits;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("l2m-nn"),
            required_features: wgpu::Features::empty(),
            required_limits,
            ..Default::default()
        }))
        .map_err(|e| GpuError::RequestDevice {
            adapter: info.name.clone(),
            message: e.to_string(),
        })?;
        let limits = device.limits();
        let dummy = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("l2m-nn dummy"),
            size: 16,
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        });
        let one = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("l2m-nn one"),
            contents: bytemuck::bytes_of(&1.0f32),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        });
        // Free buffers kept for reuse: up to a quarter of the largest
        // buffer the device allows, at least 256 MiB.
        let pool = BufferPool::new((limits.max_buffer_size / 4).max(256 << 20));
        Ok(GpuContext {
            one: DeviceBuffer::unpooled(one),
            dummy: DeviceBuffer::unpooled(dummy),
            pool,
            device,
            queue,
            info,
            limits,
            im2col_budget_bytes: options.im2col_budget_bytes,
            modules: Mutex::new(HashMap::new()),
            pipelines: Mutex::new(HashMap::new()),
            counters: Counters::default(),
        })
    }

    /// The adapter's description (name, backend, device type, driver).
    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.info
    }

    /// The device limits in force.
    pub fn limits(&self) -> &wgpu::Limits {
        &self.limits
    }

    /// The underlying wgpu device.
    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    /// The underlying wgpu queue.
    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    /// Largest storage buffer one binding may cover, in bytes.
    pub fn max_binding_bytes(&self) -> u64 {
        self.limits
            .max_storage_buffer_binding_size
            .min(self.limits.max_buffer_size)
    }

    /// The im2col chunk budget in bytes (see [`GpuOptions::im2col_budget_bytes`]).
    pub fn im2col_budget_bytes(&self) -> u64 {
        self.im2col_budget_bytes
    }

    /// Buffer allocations so far: created on the device or reused from the pool.
    pub fn pool_stats(&self) -> PoolStats {
        self.pool.stats()
    }

    /// Frees the pool's idle buffers (they are kept for reuse otherwise).
    pub fn trim_pool(&self) {
        self.pool.trim();
    }

    /// Submits the clears owed to reused buffers now.
    pub(crate) fn flush_clears(&self) {
        self.pool
            .submit_after_clears(&self.device, &self.queue, None);
    }

    /// The host↔device traffic so far (see [`Transfers`]).
    pub fn transfers(&self) -> Transfers {
        self.counters.read()
    }

    /// Number of pipelines compiled so far (for tests of the cache).
    pub fn cached_pipeline_count(&self) -> usize {
        self.pipelines.lock().map(|p| p.len()).unwrap_or(0)
    }

    /// Blocks until all submitted work has finished.
    pub fn synchronize(&self) -> Result<(), GpuError> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| GpuError::Readback(e.to_string()))
    }

    fn pipeline(
        &self,
        shader: &Shader,
        entry: &'static str,
        constants: &[(&'static str, f64)],
    ) -> Result<std::sync::Arc<CachedPipeline>, GpuError> {
        let key: PipelineKey = (
            shader.name,
            entry,
            constants.iter().map(|(k, v)| (*k, v.to_bits())).collect(),
        );
        if let Some(p) = self
            .pipelines
            .lock()
            .expect("pipeline cache poisoned")
            .get(&key)
        {
            return Ok(p.clone());
        }
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = {
            let mut modules = self.modules.lock().expect("module cache poisoned");
            modules
                .entry(shader.name)
                .or_insert_with(|| {
                    self.device
                        .create_shader_module(wgpu::ShaderModuleDescriptor {
                            label: Some(shader.name),
                            source: wgpu::ShaderSource::Wgsl(shader.source.into()),
                        })
                })
                .clone()
        };
        let pipeline = self
            .device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: None,
                module: &module,
                entry_point: Some(entry),
                compilation_options: wgpu::PipelineCompilationOptions {
                    constants,
                    zero_initialize_workgroup_memory: true,
                },
                cache: None,
            });
        if let Some(err) = pollster::block_on(scope.pop()) {
            // Drop the broken module so a later call reports the error again.
            self.modules
                .lock()
                .expect("module cache poisoned")
                .remove(shader.name);
            return Err(GpuError::Shader {
                shader: shader.name,
                entry,
                message: err.to_string(),
            });
        }
        let layout = pipeline.get_bind_group_layout(0);
        let cached = std::sync::Arc::new(CachedPipeline { pipeline, layout });
        self.pipelines
            .lock()
            .expect("pipeline cache poisoned")
            .insert(key, cached.clone());
        Ok(cached)
    }

    /// Starts a batch of dispatches recorded into one command encoder.
    pub(crate) fn batch(&self) -> Batch<'_> {
        Batch {
            ctx: self,
            encoder: self
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("l2m-nn"),
                }),
            held: Vec::new(),
        }
    }

    /// Workgroup counts for `n` invocations of a 1-D kernel with workgroup size `wg`,
    /// spread over x and y when x would exceed the per-dimension limit. Kernels
    /// rebuild the linear index as `(wid.y * nwg.x + wid.x) * wg + lid.x`.
    pub(crate) fn groups_1d(&self, n: usize, wg: u32) -> [u32; 3] {
        let groups = n.div_ceil(wg as usize).max(1);
        let max_x = self.limits.max_compute_workgroups_per_dimension.max(1) as usize;
        if groups <= max_x {
            [groups as u32, 1, 1]
        } else {
            [max_x as u32, groups.div_ceil(max_x) as u32, 1]
        }
    }
}

/// Dispatches recorded into one command encoder and submitted together.
pub(crate) struct Batch<'a> {
    ctx: &'a GpuContext,
    encoder: wgpu::CommandEncoder,
    /// Every buffer recorded so far, held until the submit: a buffer
    /// dropped by its op before then must not go back to the pool, where
    /// another op could take it and be submitted first.
    held: Vec<DeviceBuffer>,
}

impl Batch<'_> {
    /// Records one dispatch. Binding 0 is a uniform buffer holding `params` (32-bit
    /// words), bindings 1.. are `buffers` in order.
    pub(crate) fn dispatch(
        &mut self,
        shader: &Shader,
        entry: &'static str,
        constants: &[(&'static str, f64)],
        params: &[u32],
        buffers: &[&DeviceBuffer],
        groups: [u32; 3],
    ) -> Result<(), GpuError> {
        let cached = self.ctx.pipeline(shader, entry, constants)?;
        let mut words = params.to_vec();
        while words.is_empty() || !words.len().is_multiple_of(4) {
            words.push(0);
        }
        self.ctx.counters.dispatch(4 * words.len() as u64);
        let uniform = self
            .ctx
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("l2m-nn params"),
                contents: bytemuck::cast_slice(&words),
                usage: wgpu::BufferUsages::UNIFORM,
            });
        let mut entries = Vec::with_capacity(buffers.len() + 1);
        entries.push(wgpu::BindGroupEntry {
            binding: 0,
            resource: uniform.as_entire_binding(),
        });
        self.held.extend(buffers.iter().map(|b| (*b).clone()));
        for (i, b) in buffers.iter().enumerate() {
            entries.push(wgpu::BindGroupEntry {
                binding: i as u32 + 1,
                resource: b.as_entire_binding(),
            });
        }
        let bind_group = self
            .ctx
            .device
            .create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(entry),
                layout: &cached.layout,
                entries: &entries,
            });
        let mut pass = self
            .encoder
            .begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some(entry),
                timestamp_writes: None,
            });
        pass.set_pipeline(&cached.pipeline);
        pass.set_bind_group(0, &bind_group, &[]);
        pass.dispatch_workgroups(groups[0], groups[1], groups[2]);
        Ok(())
    }

    /// Records a buffer-to-buffer copy of `bytes` bytes.
    pub(crate) fn copy(&mut self, src: &DeviceBuffer, dst: &DeviceBuffer, bytes: u64) {
        self.copy_at(src, 0, dst, 0, bytes);
    }

    /// Records a copy of `bytes` bytes from `src` at `src_off` to `dst` at
    /// `dst_off` (offsets and size multiples of 4).
    pub(crate) fn copy_at(
        &mut self,
        src: &DeviceBuffer,
        src_off: u64,
        dst: &DeviceBuffer,
        dst_off: u64,
        bytes: u64,
    ) {
        if bytes > 0 {
            self.held.extend([src.clone(), dst.clone()]);
            self.encoder
                .copy_buffer_to_buffer(src, src_off, dst, dst_off, bytes);
        }
    }

    /// Submits the recorded work (does not wait for it), after the clears
    /// owed to reused buffers, in the same submission.
    pub(crate) fn submit(self) {
        self.ctx.pool.submit_after_clears(
            &self.ctx.device,
            &self.ctx.queue,
            Some(self.encoder.finish()),
        );
        // Back to the pool only now: later work is queued after this.
        drop(self.held);
    }
}
