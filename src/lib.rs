//! # dmbd — Distributed Model-Based Diffusion for multi-robot trajectory optimisation
//!
//! Each robot denoises *its own* control trajectory with a local score estimated from
//! sampled candidates scored by its private objective, conditioned on the other robots'
//! broadcast state trajectories. A server only aggregates and re-broadcasts.
//!
//! ## Architecture map (dependencies point downwards)
//! Each module uses only modules listed above it (`tests/module_graph.rs` checks this map
//! against the imports, and that no import cycle exists).
//! - [`math`]: `Real = f32`, [`math::Pose`], numbers formatted for people.
//! - [`settings`]: DMBD's algorithmic choices as data (profiles `paper` and `scale`, the
//!   world's `dmbd` block and the `--dmbd` flag).
//! - [`geometry`]: footprints and the per-shape-pair penalty / exact collision functions.
//! - [`dynamics`]: the four dynamics models, one step and rollouts.
//! - [`cost`]: cost terms as plain data and their fused per-step evaluation.
//! - [`world`]: RON world files → validated [`world::Scenario`]; seeded initial conditions;
//!   generators for the paper's world families; warnings about worlds that will not plan as
//!   meant ([`world::lint`]).
//! - [`broadcast`]: what robots know of each other: the server's broadcast of every
//!   robot's poses, prepared once per entry as a shared track with a broad phase.
//! - [`problem`]: a robot's private [`problem::LocalProblem`] and the fused rollout + cost of
//!   one candidate against the broadcast.
//! - [`diffusion`]: the noise schedule and the per-robot reverse step (sample → weight →
//!   mean → update).
//! - [`backend`]: the [`backend::Backend`] trait, random streams, normals and the initial
//!   iterate, and the parallel CPU implementation with its lane kernel ([`backend::lanes`])
//!   and the per-candidate reference kernel it is tested against; [`backend::table`], the
//!   word table of the robots' private problems with its Rust reference interpreter and WGSL
//!   prelude; and, with the `gpu` feature, the wgpu backend that runs whole DMBD plans on a
//!   device (`backend::gpu`), which reports its device as a [`backend::GpuReport`].
//! - [`team`]: robots as bevy_ecs entities, the server's aggregation system, protocol
//!   messages and the [`team::Transport`] trait.
//! - [`planner`]: the [`planner::Planner`] trait, the loop owner [`planner::run`], DMBD and
//!   the centralised baselines (MBD, CEM, MPPI, D4orm) over a streamed joint sampler.
//! - [`validation`]: exact collision / goal checks of a plan against the world.
//! - [`memory`]: the estimate of every buffer a run keeps, checked against the memory
//!   budget before anything is allocated; the process's peak RSS.
//! - [`sim`]: plans in rapier2d: open-loop execution under disturbances with contacts and
//!   clearances, and closed-loop receding-horizon replanning.
//! - [`viewer`]: the self-contained HTML viewer (`index.html`), robot colours and the
//!   animated GIF.
//! - [`net`]: robots as separate processes (issue 6): the wire protocol, the server's and a
//!   robot's loops over any link with round deadlines, stale / lost robots and rejoin,
//!   sender-side fault injection and (feature `zenoh`) the zenoh sessions.
//! - [`report`]: the run report (JSON schema), human text and SVG pictures; it sits above
//!   everything it describes and turns itself into the viewer's input.
//! - [`import`]: other projects' instance formats as world files (the CL-CBS benchmark's
//!   YAML, [`import::cl_cbs`]); an adapter nothing else depends on.
//! - [`experiment`]: one run end to end (plan → roll out → validate → report).
//! - [`bench`](mod@bench): the experiment harness: sweeps over N × planners × seeds, resumable
//!   `trials.jsonl`, summaries (Wilson intervals, CSV, Markdown), SVG plots and the bench
//!   page.
//! - [`ros`] (feature `ros2`): ROS 2 interoperability, an adapter: plans and executions as
//!   ROS 2 messages in MCAP recordings and live over DDS (`dmbd ros2`).
//! - [`cli`]: the `dmbd` command line (including `bench-net`, the fault experiment).

pub mod backend;
pub mod bench;
pub mod broadcast;
pub mod cli;
pub mod cost;
pub mod diffusion;
pub mod dynamics;
pub mod experiment;
pub mod geometry;
pub mod import;
pub mod math;
pub mod memory;
pub mod net;
pub mod planner;
pub mod problem;
pub mod report;
#[cfg(feature = "ros2")]
pub mod ros;
pub mod settings;
pub mod sim;
pub mod team;
pub mod validation;
pub mod viewer;
pub mod world;
