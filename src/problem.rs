//! A robot's private local problem and the fused rollout + cost of one candidate.
//!
//! [`LocalProblem`] is everything robot k knows privately (dynamics, footprint, start, goal,
//! cost terms, sample count, temperature) plus the public world map (obstacles, elevator
//! zones, dt, T). What it learns about other robots comes only through a
//! [`crate::team::Broadcast`], turned once per denoising step into [`Neighbour`]s by
//! [`LocalProblem::neighbours`].

use crate::cost::{CostAccumulator, Goal3, Neighbour, StepView, Term, lerp_pose};
use crate::dynamics::{Dynamics, MAX_CONTROL, State, StepContext};
use crate::geometry::{Footprint, Obstacle, ObstacleGrid, Zone};
use crate::math::{Pose, Real};
use crate::team::Broadcast;
use crate::world::Scenario;

/// Robot k's private problem.
#[derive(Clone, Debug)]
pub struct LocalProblem {
    /// Index of the robot in the team (its id on the broadcast).
    pub index: usize,
    /// Name.
    pub name: String,
    /// Dynamics model.
    pub dynamics: Dynamics,
    /// Footprint.
    pub footprint: Footprint,
    /// Initial state.
    pub start: State,
    /// Floor for models without z.
    pub floor: Real,
    /// Goal (a zero goal when the robot has none; then no term reads it).
    pub goal: Goal3,
    /// Private cost terms.
    pub costs: Vec<Term>,
    /// Samples per step.
    pub samples: usize,
    /// Softmax temperature.
    pub temperature: Real,
    /// Integration step.
    pub dt: Real,
    /// Horizon.
    pub horizon: usize,
    /// Public map: obstacles.
    pub obstacles: Vec<Obstacle>,
    /// Public map: elevator zones.
    pub zones: Vec<Zone>,
    /// Broad phase over the obstacles for this robot's footprint.
    pub obstacle_grid: ObstacleGrid,
}

/// Counts of work done while evaluating candidates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WorkCounts {
    /// Candidate trajectories rolled out.
    pub rollouts: u64,
    /// Single-robot dynamics steps.
    pub rollout_steps: u64,
    /// Robot–robot pair checks that survived culling.
    pub pair_checks: u64,
}

impl WorkCounts {
    /// Add another count.
    pub fn add(&mut self, o: &WorkCounts) {
        self.rollouts += o.rollouts;
        self.rollout_steps += o.rollout_steps;
        self.pair_checks += o.pair_checks;
    }
}

impl LocalProblem {
    /// Robot `k`'s local problem in a scenario: its own spec and the public map only.
    pub fn from_scenario(sc: &Scenario, k: usize) -> Self {
        let r = &sc.robots[k];
        LocalProblem {
            index: k,
            name: r.name.clone(),
            dynamics: r.dynamics,
            footprint: r.footprint,
            start: r.start,
            floor: r.floor,
            goal: r.goal.unwrap_or([0.0; 3]),
            costs: r.costs.clone(),
            samples: r.samples,
            temperature: r.temperature,
            dt: sc.dt,
            horizon: sc.horizon,
            obstacles: sc.obstacles.clone(),
            zones: sc.elevators.clone(),
            obstacle_grid: match r.footprint {
                Footprint::Rect { length, width, .. } => ObstacleGrid::for_box(
                    &sc.obstacles,
                    0.5 * length,
                    0.5 * width,
                    r.footprint.bounding_radius(),
                ),
                Footprint::Circle { radius } => ObstacleGrid::new(&sc.obstacles, radius),
            },
        }
    }

    /// Control dimension m.
    pub fn control_dim(&self) -> usize {
        self.dynamics.control_dim()
    }

    /// Length of a control trajectory (T·m).
    pub fn control_len(&self) -> usize {
        self.horizon * self.control_dim()
    }

    fn ctx(&self) -> StepContext<'_> {
        StepContext {
            dt: self.dt,
            zones: &self.zones,
            footprint: self.footprint,
        }
    }

    /// The poses `x(1) … x(T)` of a control trajectory under this robot's model.
    pub fn rollout_poses(&self, controls: &[Real]) -> Vec<Pose> {
        let mut states = Vec::with_capacity(self.horizon);
        self.dynamics
            .rollout(&self.start, controls, &self.ctx(), &mut states);
        states
            .iter()
            .map(|s| self.dynamics.pose(s, self.floor))
            .collect()
    }

    /// The states `x(1) … x(T)` of a control trajectory.
    pub fn rollout_states(&self, controls: &[Real]) -> Vec<State> {
        let mut states = Vec::with_capacity(self.horizon);
        self.dynamics
            .rollout(&self.start, controls, &self.ctx(), &mut states);
        states
    }

    /// Prepare the other robots of a broadcast for this robot's cost: placed footprints per
    /// step, and the collision weight this robot's own terms give each of them.
    pub fn neighbours(&self, b: &Broadcast) -> Vec<Neighbour> {
        let mut out = Vec::with_capacity(b.robots.len().saturating_sub(1));
        let coll = self.costs.iter().find_map(|t| match t {
            Term::RobotCollision {
                weight,
                per_robot,
                swept,
                ..
            } => Some((*weight, per_robot, *swept)),
            _ => None,
        });
        let Some((weight, per_robot, swept)) = coll else {
            return out;
        };
        for (j, r) in b.robots.iter().enumerate() {
            if j == self.index {
                continue;
            }
            let w = per_robot.get(&r.name).copied().unwrap_or(weight);
            if w == 0.0 {
                continue;
            }
            let at = |poses: &[Pose], z: Vec<Real>| {
                let placed: Vec<_> = poses.iter().map(|p| r.footprint.place(p)).collect();
                Neighbour {
                    centers: placed.iter().map(|p| p.center()).collect(),
                    placed,
                    z,
                    bound: r.footprint.bounding_radius(),
                    weight: w,
                    swept: Vec::new(),
                }
            };
            let mut n = at(&r.poses, r.poses.iter().map(|p| p.z).collect());
            for k in 1..=swept {
                let f = k as Real / (swept + 1) as Real;
                let mid: Vec<Pose> = (0..r.poses.len())
                    .map(|i| {
                        if i == 0 {
                            r.poses[0]
                        } else {
                            lerp_pose(&r.poses[i - 1], &r.poses[i], f)
                        }
                    })
                    .collect();
                let mut z: Vec<Real> = mid.iter().map(|p| p.z).collect();
                if let Some(z0) = z.first_mut() {
                    *z0 = Real::NAN;
                }
                n.swept.push(at(&mid, z));
            }
            out.push(n);
        }
        out
    }

    /// Cost of one candidate control trajectory (row-major `T × m`), rolled out from the
    /// start and scored against `others`, without storing its trajectory.
    #[inline]
    pub fn candidate_cost(
        &self,
        controls: &[Real],
        others: &[Neighbour],
        counts: &mut WorkCounts,
    ) -> Real {
        let m = self.control_dim();
        let ctx = self.ctx();
        let bound = self.footprint.bounding_radius();
        let mut acc = CostAccumulator::default();
        let mut s = self.start;
        let mut prev = self.dynamics.pose(&s, self.floor);
        for (i, u) in controls.chunks_exact(m).enumerate() {
            let mut c = [0.0; MAX_CONTROL];
            c[..m].copy_from_slice(u);
            for x in &c[..m] {
                acc.control_sq += x * x;
            }
            s = self.dynamics.step(&s, &c, &ctx);
            let pose = self.dynamics.pose(&s, self.floor);
            let placed = self.footprint.place(&pose);
            let view = StepView {
                t: i + 1,
                pose,
                speed_sq: self.dynamics.speed_sq(&s),
                placed,
                center: placed.center(),
                bound,
                prev,
                footprint: self.footprint,
                obstacles: &self.obstacles,
                grid: &self.obstacle_grid,
                others,
            };
            acc.add_step(&self.costs, &self.goal, self.horizon, &view);
            prev = pose;
        }
        counts.rollouts += 1;
        counts.rollout_steps += self.horizon as u64;
        counts.pair_checks += acc.pair_checks;
        acc.finish(&self.costs)
    }
}
