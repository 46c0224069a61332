//! The wgpu backend (feature `gpu`): whole DMBD plans on a device, every robot at once.
//!
//! [`GpuBackend`] opens an adapter and compiles the kernels of `assets/shaders/dmbd.wgsl`
//! once. [`GpuPlan`] holds one team's device buffers: the word table of the robots'
//! private problems ([`super::table`]), their iterates `Y_k`, the broadcast, candidate
//! costs and weights, and per-step statistics. Candidates are never stored: the counter
//! RNG regenerates them in the weighted mean. Each reverse step is four dispatches in one
//! compute pass (sample + rollout + cost, softmax, weighted mean + update, next broadcast),
//! and the steps are recorded back to back into one command encoder: a whole plan is
//! **one queue submit**, and the host reads back only the final controls, the per-step
//! statistics (best cost, effective sample size, pair checks: 12 bytes per robot and
//! step) and, when asked, the kept history.
//!
//! Heterogeneous teams share every dispatch: robot k is the y index of the sample and mean
//! dispatches, and its threads stop at its own sample count and control length.
//!
//! The [`super::Backend`] trait's per-step entry point is not how this backend plans: DMBD
//! asks [`super::Backend::gpu`] for the device and runs whole plans; the per-step trait
//! methods (used by the centralised baselines, which have no device path) run on the
//! host CPU backend returned by [`super::Backend::host`].

use std::borrow::Cow;
use std::sync::{Arc, Mutex};

use thiserror::Error;

use super::cpu::CpuBackend;
use super::table::{BCAST_FLOATS, Tables, seed_key, wgsl_prelude};
use super::{Backend, RobotJob, RobotStepStats, StepOutcome};
use crate::diffusion::StepParams;
use crate::math::Real;
use crate::problem::LocalProblem;

/// The WGSL source of the kernels (without the generated layout prelude).
pub const SHADER: &str = include_str!("../../../assets/shaders/dmbd.wgsl");

/// Bytes between two steps' parameter blocks in the uniform buffer (the dynamic-offset
/// alignment every adapter accepts).
const PARAM_STRIDE: u64 = 256;
/// Words of one step's parameter block.
const PARAM_WORDS: usize = 12;
/// Threads per workgroup of the sample and broadcast kernels.
const WG: u32 = 64;

/// Why the GPU backend cannot run.
#[derive(Debug, Error)]
pub enum GpuError {
    /// No adapter at all (no Vulkan, Metal, DX12 or GL driver could be loaded).
    #[error(
        "no GPU adapter found ({0}); install a GPU driver or a software one (Debian: \
         `apt-get install mesa-vulkan-drivers libvulkan1` for lavapipe), or use --backend cpu"
    )]
    NoAdapter(String),
    /// Only CPU (software) adapters exist and a hardware one was asked for.
    #[error("no hardware GPU adapter (only the software adapter {0})")]
    NoHardware(String),
    /// A hardware adapter was asked for and the machine has no GPU device at all (Linux);
    /// nothing was loaded.
    #[error("{0}")]
    NoDevice(String),
    /// The adapter would not open a device or compile the kernels.
    #[error("cannot use the GPU adapter {adapter}: {message}")]
    Device {
        /// Adapter name.
        adapter: String,
        /// What went wrong.
        message: String,
    },
    /// A buffer of the plan exceeds the device's limits.
    #[error("the plan's {what} buffer needs {bytes} bytes, more than the device allows ({limit})")]
    TooLarge {
        /// Which buffer.
        what: &'static str,
        /// Bytes needed.
        bytes: u64,
        /// The device limit.
        limit: u64,
    },
    /// The world uses something the device kernels do not implement.
    #[error("the gpu backend does not support {0}; use --backend cpu")]
    Unsupported(String),
    /// The device reported an error while planning.
    #[error("GPU error while planning: {0}")]
    Runtime(String),
    /// The host worker threads could not start.
    #[error("cannot start worker threads: {0}")]
    Threads(#[from] rayon::ThreadPoolBuildError),
}

/// Which adapters [`GpuBackend::new`] accepts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AdapterChoice {
    /// Only a hardware adapter (device type other than CPU): what `--backend auto` wants.
    Hardware,
    /// The best adapter there is, software (lavapipe, llvmpipe) included.
    Any,
}

/// What the report says about the device.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct AdapterSummary {
    /// Adapter name (`llvmpipe (LLVM 15.0.6, 256 bits)`, `NVIDIA H100 …`).
    pub name: String,
    /// Driver name.
    pub driver: String,
    /// Driver details (version).
    pub driver_info: String,
    /// Graphics API (`Vulkan`, `Metal`, `Dx12`, `Gl`).
    pub api: String,
    /// Device type (`DiscreteGpu`, `Cpu`, …).
    pub device_type: String,
}

struct Shared {
    device: wgpu::Device,
    queue: wgpu::Queue,
    adapter: AdapterSummary,
    limits: wgpu::Limits,
    layout0: wgpu::BindGroupLayout,
    layout1: wgpu::BindGroupLayout,
    sample: wgpu::ComputePipeline,
    softmax: wgpu::ComputePipeline,
    mean: wgpu::ComputePipeline,
    broadcast: wgpu::ComputePipeline,
    errors: Arc<Mutex<Vec<String>>>,
}

/// An open wgpu device with the DMBD kernels compiled, and the host CPU backend for the
/// per-step work of planners without a device path.
pub struct GpuBackend {
    shared: Arc<Shared>,
    cpu: CpuBackend,
}

fn rank(info: &wgpu::AdapterInfo) -> (u32, u32) {
    let kind = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    };
    let api = match info.backend {
        wgpu::Backend::Vulkan | wgpu::Backend::Metal | wgpu::Backend::Dx12 => 0,
        _ => 1,
    };
    (kind, api)
}

fn summary(info: &wgpu::AdapterInfo) -> AdapterSummary {
    AdapterSummary {
        name: info.name.clone(),
        driver: info.driver.clone(),
        driver_info: info.driver_info.clone(),
        api: format!("{:?}", info.backend),
        device_type: format!("{:?}", info.device_type),
    }
}

/// On Linux, why no hardware GPU can be present: no render node (`/dev/dri/renderD*`), no
/// NVIDIA device (`/dev/nvidia0` …) and no WSL GPU (`/dev/dxg`). Checked before any driver
/// is loaded, so that `--backend auto` on a machine without a GPU neither loads the
/// software Vulkan driver (about 70 MB resident) nor waits for it. `None` elsewhere, or
/// when such a node exists (the adapters are then enumerated as usual).
fn no_gpu_device_node() -> Option<String> {
    if !cfg!(target_os = "linux") {
        return None;
    }
    let has = |dir: &str, prefix: &str| {
        std::fs::read_dir(dir).is_ok_and(|d| {
            d.flatten()
                .any(|e| e.file_name().to_string_lossy().starts_with(prefix))
        })
    };
    let present = has("/dev/dri", "renderD")
        || has("/dev", "nvidia")
        || std::path::Path::new("/dev/dxg").exists();
    (!present).then(|| {
        "no GPU device on this machine (no /dev/dri/renderD*, /dev/nvidia* or /dev/dxg), so no \
         driver was loaded"
            .to_string()
    })
}

impl GpuBackend {
    /// Open the best adapter allowed by `choice` (the `WGPU_BACKEND` environment variable,
    /// e.g. `vulkan` or `gl`, restricts the APIs tried) and compile the kernels; `threads`
    /// host workers (0: one per core) serve the planners without a device path.
    pub fn new(choice: AdapterChoice, threads: usize) -> Result<Self, GpuError> {
        if choice == AdapterChoice::Hardware
            && let Some(why) = no_gpu_device_node()
        {
            return Err(GpuError::NoDevice(why));
        }
        let desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        let backends = desc.backends;
        let instance = wgpu::Instance::new(desc);
        let mut adapters = pollster::block_on(instance.enumerate_adapters(backends));
        if adapters.is_empty() {
            return Err(GpuError::NoAdapter(format!(
                "no Vulkan, Metal, DX12 or GL driver could be loaded for the APIs {backends:?}"
            )));
        }
        adapters.sort_by_key(|a| rank(&a.get_info()));
        let adapter = adapters.remove(0);
        let info = adapter.get_info();
        if choice == AdapterChoice::Hardware && info.device_type == wgpu::DeviceType::Cpu {
            return Err(GpuError::NoHardware(format!(
                "{} via {:?}, driver {}",
                info.name, info.backend, info.driver
            )));
        }
        let adapter_summary = summary(&info);
        let fail = |message: String| GpuError::Device {
            adapter: info.name.clone(),
            message,
        };
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("dmbd"),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| fail(e.to_string()))?;
        let errors: Arc<Mutex<Vec<String>>> = Arc::default();
        let sink = errors.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut v) = sink.lock() {
                v.push(e.to_string());
            }
        }));
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let source = format!("{}\n{}", wgsl_prelude(), SHADER);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("dmbd.wgsl"),
            source: wgpu::ShaderSource::Wgsl(Cow::Owned(source)),
        });
        let storage = |binding: u32, read_only: bool| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let layout0 = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("dmbd buffers"),
            entries: &[
                storage(0, true),
                storage(1, false),
                storage(2, false),
                storage(3, false),
                storage(4, false),
                storage(5, false),
                storage(6, false),
                storage(7, true),
            ],
        });
        let layout1 = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("dmbd step"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: true,
                    min_binding_size: std::num::NonZeroU64::new(PARAM_WORDS as u64 * 4),
                },
                count: None,
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("dmbd"),
            bind_group_layouts: &[Some(&layout0), Some(&layout1)],
            immediate_size: 0,
        });
        let pipeline = |entry: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&layout),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let sample = pipeline("sample_cost");
        let softmax = pipeline("softmax");
        let mean = pipeline("mean_update");
        let broadcast = pipeline("broadcast");
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(fail(format!("the kernels do not compile: {e}")));
        }
        Ok(GpuBackend {
            shared: Arc::new(Shared {
                device,
                queue,
                adapter: adapter_summary,
                limits,
                layout0,
                layout1,
                sample,
                softmax,
                mean,
                broadcast,
                errors,
            }),
            cpu: CpuBackend::new(threads)?,
        })
    }

    /// The adapter the backend runs on.
    pub fn adapter(&self) -> &AdapterSummary {
        &self.shared.adapter
    }

    /// The host CPU backend.
    pub fn cpu(&self) -> &CpuBackend {
        &self.cpu
    }
}

impl Backend for GpuBackend {
    fn name(&self) -> &'static str {
        "gpu"
    }

    fn threads(&self) -> usize {
        self.cpu.threads()
    }

    /// Runs on the host CPU: this backend plans whole DMBD runs on the device through
    /// [`GpuPlan`] instead (see the module docs).
    fn denoise_step(&self, jobs: &mut [RobotJob<'_>], params: &StepParams) -> StepOutcome {
        self.cpu.denoise_step(jobs, params)
    }

    fn host(&self) -> Option<&dyn Backend> {
        Some(&self.cpu)
    }

    fn gpu(&self) -> Option<&GpuBackend> {
        Some(self)
    }
}

/// Options of a [`GpuPlan`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PlanOptions {
    /// Planner seed (keys the counter RNG).
    pub seed: u64,
    /// Reverse steps the plan will encode (sizes the per-step buffers).
    pub steps: usize,
    /// Keep every robot's controls every this many steps (0: never), as the CPU planner.
    pub history_every: usize,
    /// Submit after this many encoded steps (0: one submit for the whole plan).
    pub steps_per_submit: usize,
    /// Room for explicit candidates (parity tests): `S_max` per robot.
    pub explicit_candidates: bool,
}

/// Counters of what crossed between host and device.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Traffic {
    /// Queue submits.
    pub submits: u64,
    /// Bytes read back to the host.
    pub readback_bytes: u64,
    /// Bytes written to the device.
    pub upload_bytes: u64,
    /// Compute dispatches recorded.
    pub dispatches: u64,
}

/// What a finished plan reads back.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlanResult {
    /// Final controls per robot.
    pub controls: Vec<Vec<Real>>,
    /// Per step, per robot: best candidate cost and effective sample size.
    pub stats: Vec<Vec<RobotStepStats>>,
    /// Robot–robot pair checks that survived culling, over all steps.
    pub pair_checks: u64,
    /// Kept controls `(steps done, per-robot controls)`.
    pub history: Vec<(usize, Vec<Vec<Real>>)>,
}

/// Raw contents of the plan's buffers (parity tests and debugging).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Snapshot {
    /// Controls of all robots, concatenated in id order.
    pub controls: Vec<Real>,
    /// Broadcast records `N × T × 8` ([`super::table::BCAST_FLOATS`]).
    pub broadcast: Vec<Real>,
    /// Candidate costs `N × S_max`.
    pub costs: Vec<Real>,
    /// Softmax weights `N × S_max`.
    pub weights: Vec<Real>,
}

/// One team's plan on the device.
pub struct GpuPlan {
    shared: Arc<Shared>,
    tables: Tables,
    opts: PlanOptions,
    tab: wgpu::Buffer,
    ctrl: wgpu::Buffer,
    bcast: wgpu::Buffer,
    costs: wgpu::Buffer,
    weights: wgpu::Buffer,
    stats: wgpu::Buffer,
    pairs: wgpu::Buffer,
    cands: wgpu::Buffer,
    params: wgpu::Buffer,
    history: wgpu::Buffer,
    bg0: wgpu::BindGroup,
    bg1: wgpu::BindGroup,
    encoder: Option<wgpu::CommandEncoder>,
    /// Steps encoded so far.
    steps: usize,
    /// Encoded steps since the last submit.
    pending_steps: usize,
    /// `(steps done, slot)` of every kept history entry.
    kept: Vec<usize>,
    traffic: Traffic,
}

fn words_bytes(words: usize) -> u64 {
    // at least 16 bytes: bindings of runtime-sized arrays must not be empty
    (words.max(4) * 4) as u64
}

impl GpuPlan {
    /// Upload a team's problems (robot k's problem becomes its own table rows) and initial
    /// controls. Nothing runs until a step or broadcast is encoded.
    pub fn new(
        gpu: &GpuBackend,
        problems: &[LocalProblem],
        controls: &[Vec<Real>],
        opts: PlanOptions,
    ) -> Result<Self, GpuError> {
        let shared = gpu.shared.clone();
        let tables = Tables::build(problems);
        let n = tables.robots;
        let slots = opts.steps + 1;
        let device = &shared.device;
        let max = shared
            .limits
            .max_storage_buffer_binding_size
            .min(shared.limits.max_buffer_size);
        let ctrl_words = tables.ctrl.iter().map(|c| c.1).sum::<usize>();
        let sizes = [
            ("table", words_bytes(tables.words.len())),
            ("controls", words_bytes(ctrl_words)),
            ("broadcast", words_bytes(n * tables.horizon * BCAST_FLOATS)),
            ("costs", words_bytes(n * tables.s_max)),
            ("statistics", words_bytes(slots * n * 2)),
            (
                "candidates",
                words_bytes(if opts.explicit_candidates {
                    n * tables.s_max * tables.len_max
                } else {
                    1
                }),
            ),
            (
                "history",
                words_bytes(ctrl_words * history_slots(opts.steps, opts.history_every)),
            ),
        ];
        for (what, bytes) in sizes {
            if bytes > max {
                return Err(GpuError::TooLarge {
                    what,
                    bytes,
                    limit: max,
                });
            }
        }
        if n as u64 > shared.limits.max_compute_workgroups_per_dimension as u64
            || tables.s_max.div_ceil(WG as usize) as u64
                > shared.limits.max_compute_workgroups_per_dimension as u64
            || tables.len_max.div_ceil(4) as u64
                > shared.limits.max_compute_workgroups_per_dimension as u64
        {
            return Err(GpuError::TooLarge {
                what: "dispatch",
                bytes: tables.s_max as u64,
                limit: shared.limits.max_compute_workgroups_per_dimension as u64,
            });
        }
        let scope = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let storage = wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_SRC
            | wgpu::BufferUsages::COPY_DST;
        let buffer = |label: &str, bytes: u64, usage: wgpu::BufferUsages| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: bytes,
                usage,
                mapped_at_creation: false,
            })
        };
        let tab = buffer("table", sizes[0].1, storage);
        let ctrl = buffer("controls", sizes[1].1, storage);
        let bcast = buffer("broadcast", sizes[2].1, storage);
        let costs = buffer("costs", sizes[3].1, storage);
        let weights = buffer("weights", sizes[3].1, storage);
        let stats = buffer("statistics", sizes[4].1, storage);
        let pairs = buffer("pair checks", words_bytes(slots * n), storage);
        let cands = buffer("candidates", sizes[5].1, storage);
        let history = buffer(
            "history",
            sizes[6].1,
            wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
        );
        let params = buffer(
            "step parameters",
            slots as u64 * PARAM_STRIDE,
            wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        );
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Runtime(format!("cannot allocate the plan: {e}")));
        }
        fn entry(binding: u32, b: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
            wgpu::BindGroupEntry {
                binding,
                resource: b.as_entire_binding(),
            }
        }
        let bg0 = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("dmbd buffers"),
            layout: &shared.layout0,
            entries: &[
                entry(0, &tab),
                entry(1, &ctrl),
                entry(2, &bcast),
                entry(3, &costs),
                entry(4, &weights),
                entry(5, &stats),
                entry(6, &pairs),
                entry(7, &cands),
            ],
        });
        let bg1 = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("dmbd step"),
            layout: &shared.layout1,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &params,
                    offset: 0,
                    size: std::num::NonZeroU64::new(PARAM_WORDS as u64 * 4),
                }),
            }],
        });
        let mut plan = GpuPlan {
            shared,
            tables,
            opts,
            tab,
            ctrl,
            bcast,
            costs,
            weights,
            stats,
            pairs,
            cands,
            params,
            history,
            bg0,
            bg1,
            encoder: None,
            steps: 0,
            pending_steps: 0,
            kept: Vec::new(),
            traffic: Traffic::default(),
        };
        let (words, tab) = (plan.tables.words.clone(), plan.tab.clone());
        plan.write(&tab, 0, bytemuck::cast_slice(&words));
        plan.set_controls(controls);
        Ok(plan)
    }

    /// The word table of the team.
    pub fn tables(&self) -> &Tables {
        &self.tables
    }

    /// Host–device traffic so far.
    pub fn traffic(&self) -> Traffic {
        self.traffic
    }

    /// Steps encoded so far.
    pub fn steps(&self) -> usize {
        self.steps
    }

    fn write(&mut self, buf: &wgpu::Buffer, offset: u64, bytes: &[u8]) {
        if bytes.is_empty() {
            return;
        }
        self.shared.queue.write_buffer(buf, offset, bytes);
        self.traffic.upload_bytes += bytes.len() as u64;
    }

    /// Overwrite every robot's iterate (`controls[k]` has robot k's `T·m` values).
    pub fn set_controls(&mut self, controls: &[Vec<Real>]) {
        let mut flat = Vec::with_capacity(self.tables.ctrl.iter().map(|c| c.1).sum());
        for (k, &(_, len)) in self.tables.ctrl.iter().enumerate() {
            let c = controls.get(k).map(|v| &v[..]).unwrap_or(&[]);
            flat.extend((0..len).map(|j| c.get(j).copied().unwrap_or(0.0)));
        }
        let ctrl = self.ctrl.clone();
        self.write(&ctrl, 0, bytemuck::cast_slice(&flat));
    }

    /// Overwrite the broadcast with records (`N × T × 8`, see [`Tables::broadcast_records`]).
    pub fn set_broadcast(&mut self, records: &[Real]) {
        let b = self.bcast.clone();
        self.write(&b, 0, bytemuck::cast_slice(records));
    }

    /// Overwrite the explicit candidates (plans made with
    /// [`PlanOptions::explicit_candidates`]): `cands[k][s]` is robot k's candidate s
    /// (`T·m` values), for `s` below its sample count.
    pub fn set_candidates(&mut self, cands: &[Vec<Vec<Real>>]) {
        if !self.opts.explicit_candidates {
            return;
        }
        let len = self.tables.len_max;
        let s_max = self.tables.s_max;
        let mut flat = vec![0.0; self.tables.robots * s_max * len];
        for (k, list) in cands.iter().enumerate().take(self.tables.robots) {
            for (s, c) in list.iter().enumerate().take(s_max) {
                let base = (k * s_max + s) * len;
                let l = c.len().min(len);
                flat[base..base + l].copy_from_slice(&c[..l]);
            }
        }
        let b = self.cands.clone();
        self.write(&b, 0, bytemuck::cast_slice(&flat));
    }

    fn encoder(&mut self) -> &mut wgpu::CommandEncoder {
        let device = &self.shared.device;
        self.encoder.get_or_insert_with(|| {
            device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("dmbd plan"),
            })
        })
    }

    fn write_params(&mut self, slot: usize, p: &StepParams, explicit: bool) {
        let key = seed_key(self.opts.seed);
        let f = |x: Real| x.to_bits();
        let words: [u32; PARAM_WORDS] = [
            f(p.sigma),
            f(1.0 / p.alpha_bar.sqrt()),
            f(p.alpha_bar.sqrt()),
            f(p.alpha.sqrt()),
            f(1.0 - p.alpha_bar),
            p.step as u32,
            slot as u32,
            explicit as u32,
            key[0],
            key[1],
            0,
            0,
        ];
        let params = self.params.clone();
        self.write(
            &params,
            slot as u64 * PARAM_STRIDE,
            bytemuck::cast_slice(&words),
        );
    }

    /// Record the kernels: `which` = (sample, softmax, mean, broadcast).
    fn record(&mut self, slot: usize, which: [bool; 4]) {
        let n = self.tables.robots as u32;
        let sx = (self.tables.s_max as u32).div_ceil(WG).max(1);
        let mx = (self.tables.len_max as u32).div_ceil(4).max(1);
        let bx = n.div_ceil(WG).max(1);
        let shared = self.shared.clone();
        let (bg0, bg1) = (self.bg0.clone(), self.bg1.clone());
        let offset = (slot as u64 * PARAM_STRIDE) as u32;
        let enc = self.encoder();
        let mut dispatches = 0;
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("dmbd step"),
                timestamp_writes: None,
            });
            pass.set_bind_group(0, &bg0, &[]);
            pass.set_bind_group(1, &bg1, &[offset]);
            let kernels = [
                (&shared.sample, [sx, n]),
                (&shared.softmax, [n, 1]),
                (&shared.mean, [mx, n]),
                (&shared.broadcast, [bx, 1]),
            ];
            for ((pipeline, [x, y]), on) in kernels.into_iter().zip(which) {
                if on && n > 0 {
                    pass.set_pipeline(pipeline);
                    pass.dispatch_workgroups(x, y, 1);
                    dispatches += 1;
                }
            }
        }
        self.traffic.dispatches += dispatches;
    }

    /// Record the broadcast of the current iterates (the plan's initial broadcast).
    pub fn encode_broadcast(&mut self) {
        let slot = self.opts.steps;
        self.write_params(
            slot,
            &StepParams {
                index: 0,
                step: 0,
                alpha: 1.0,
                alpha_bar: 1.0,
                sigma: 0.0,
            },
            false,
        );
        self.record(slot, [false, false, false, true]);
    }

    /// Record one reverse step (sample, softmax, mean + update, next broadcast) with the
    /// given schedule parameters; submits when [`PlanOptions::steps_per_submit`] steps are
    /// pending.
    pub fn encode_step(&mut self, p: &StepParams) {
        let slot = self.steps.min(self.opts.steps);
        self.write_params(slot, p, false);
        self.record(slot, [true, true, true, true]);
        self.steps += 1;
        self.pending_steps += 1;
        let every = self.opts.history_every;
        if every > 0 && (self.steps.is_multiple_of(every) || self.steps == self.opts.steps) {
            let len = self.ctrl_bytes();
            let at = self.kept.len() as u64 * len;
            if at + len <= self.history.size() {
                let (ctrl, hist) = (self.ctrl.clone(), self.history.clone());
                self.encoder()
                    .copy_buffer_to_buffer(&ctrl, 0, &hist, at, len);
                self.kept.push(self.steps);
            }
        }
        if self.opts.steps_per_submit > 0 && self.pending_steps >= self.opts.steps_per_submit {
            self.submit();
        }
    }

    /// Record only the cost kernel on the explicit candidates (parity tests): costs of
    /// every robot's candidates against the current broadcast.
    pub fn encode_explicit_costs(&mut self) {
        let slot = self.opts.steps;
        let p = StepParams {
            index: 0,
            step: 0,
            alpha: 1.0,
            alpha_bar: 1.0,
            sigma: 0.0,
        };
        self.write_params(slot, &p, true);
        self.record(slot, [true, false, false, false]);
    }

    /// Record a step's sample, softmax and mean + update kernels without the broadcast
    /// that follows (parity tests).
    pub fn encode_step_without_broadcast(&mut self, p: &StepParams) {
        let slot = self.opts.steps;
        self.write_params(slot, p, false);
        self.record(slot, [true, true, true, false]);
    }

    fn ctrl_bytes(&self) -> u64 {
        (self.tables.ctrl.iter().map(|c| c.1).sum::<usize>() * 4) as u64
    }

    /// Submit what is recorded (a no-op when nothing is).
    pub fn submit(&mut self) {
        if let Some(enc) = self.encoder.take() {
            self.shared.queue.submit([enc.finish()]);
            self.traffic.submits += 1;
            self.pending_steps = 0;
        }
    }

    fn check_errors(&self) -> Result<(), GpuError> {
        let errs = self
            .shared
            .errors
            .lock()
            .map(|mut v| std::mem::take(&mut *v))
            .unwrap_or_default();
        match errs.first() {
            Some(e) => Err(GpuError::Runtime(e.clone())),
            None => Ok(()),
        }
    }

    /// Copy `regions` (buffer, bytes) into one staging buffer in the current encoder,
    /// submit, wait, and return the words of each region.
    fn read(&mut self, regions: &[(wgpu::Buffer, u64)]) -> Result<Vec<Vec<u32>>, GpuError> {
        let total: u64 = regions.iter().map(|r| r.1).sum();
        if total == 0 {
            self.submit();
            return Ok(regions.iter().map(|_| Vec::new()).collect());
        }
        let staging = self.shared.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: total,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut at = 0;
        for (buf, bytes) in regions {
            if *bytes > 0 {
                self.encoder()
                    .copy_buffer_to_buffer(buf, 0, &staging, at, *bytes);
            }
            at += bytes;
        }
        self.submit();
        let (tx, rx) = std::sync::mpsc::channel();
        staging.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.shared
            .device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::Runtime(e.to_string()))?;
        self.check_errors()?;
        match rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(GpuError::Runtime(format!("readback failed: {e}"))),
            Err(_) => return Err(GpuError::Runtime("readback never completed".into())),
        }
        let out = {
            let view = staging
                .slice(..)
                .get_mapped_range()
                .map_err(|e| GpuError::Runtime(e.to_string()))?;
            let words: &[u32] = bytemuck::cast_slice(&view);
            let mut out = Vec::with_capacity(regions.len());
            let mut at = 0usize;
            for (_, bytes) in regions {
                let w = (*bytes / 4) as usize;
                out.push(words[at..at + w].to_vec());
                at += w;
            }
            out
        };
        staging.unmap();
        self.traffic.readback_bytes += total;
        Ok(out)
    }

    fn split_controls(&self, flat: &[Real]) -> Vec<Vec<Real>> {
        self.tables
            .ctrl
            .iter()
            .map(|&(off, len)| flat[off..off + len].to_vec())
            .collect()
    }

    /// Submit everything recorded, wait, and read back the plan: final controls,
    /// per-step statistics and pair checks, and the kept history.
    pub fn finish(&mut self) -> Result<PlanResult, GpuError> {
        let n = self.tables.robots;
        let steps = self.steps.min(self.opts.steps);
        let hist_bytes = self.kept.len() as u64 * self.ctrl_bytes();
        let regions = [
            (self.ctrl.clone(), self.ctrl_bytes()),
            (self.stats.clone(), (steps * n * 2 * 4) as u64),
            (self.pairs.clone(), (steps * n * 4) as u64),
            (self.history.clone(), hist_bytes),
        ];
        let out = self.read(&regions)?;
        let f = |w: &[u32]| -> Vec<Real> { w.iter().map(|&x| Real::from_bits(x)).collect() };
        let controls = self.split_controls(&f(&out[0]));
        let st = f(&out[1]);
        let stats = (0..steps)
            .map(|i| {
                (0..n)
                    .map(|k| RobotStepStats {
                        best_cost: st[(i * n + k) * 2],
                        ess: st[(i * n + k) * 2 + 1],
                    })
                    .collect()
            })
            .collect();
        let pair_checks = out[2].iter().map(|&c| c as u64).sum();
        let hist = f(&out[3]);
        let per = self.ctrl_bytes() as usize / 4;
        let history = self
            .kept
            .iter()
            .enumerate()
            .map(|(i, &step)| (step, self.split_controls(&hist[i * per..(i + 1) * per])))
            .collect();
        Ok(PlanResult {
            controls,
            stats,
            pair_checks,
            history,
        })
    }

    /// Submit everything recorded, wait, and read back the raw controls, broadcast, costs
    /// and weights (parity tests and debugging).
    pub fn snapshot(&mut self) -> Result<Snapshot, GpuError> {
        let n = self.tables.robots;
        let cw = (n * self.tables.s_max * 4) as u64;
        let regions = [
            (self.ctrl.clone(), self.ctrl_bytes()),
            (
                self.bcast.clone(),
                (n * self.tables.horizon * BCAST_FLOATS * 4) as u64,
            ),
            (self.costs.clone(), cw),
            (self.weights.clone(), cw),
        ];
        let out = self.read(&regions)?;
        let f = |w: &[u32]| -> Vec<Real> { w.iter().map(|&x| Real::from_bits(x)).collect() };
        Ok(Snapshot {
            controls: f(&out[0]),
            broadcast: f(&out[1]),
            costs: f(&out[2]),
            weights: f(&out[3]),
        })
    }
}

fn history_slots(steps: usize, every: usize) -> usize {
    steps.checked_div(every).map_or(0, |k| k + 1)
}
