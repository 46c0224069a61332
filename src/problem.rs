//! A robot's private local problem and the fused rollout + cost of one candidate.
//!
//! [`LocalProblem`] is everything robot k knows privately (dynamics, footprint, start, goal,
//! cost terms, sample count, temperature) plus the public world map (obstacles, elevator
//! zones, dt, T). What it learns about other robots comes only through a
//! [`crate::broadcast::Broadcast`], turned once per denoising step into [`Neighbour`]s by
//! [`LocalProblem::neighbours`].

use crate::broadcast::Broadcast;
use crate::cost::{
    CostAccumulator, Goal3, Neighbour, Neighbours, StepView, Term, wall_allowance, wall_overhang,
};
use crate::dynamics::{Dynamics, MAX_CONTROL, State, StepContext};
use crate::geometry::{Footprint, Obstacle, ObstacleGrid, Zone, collide_obstacle, collide_placed};
use crate::math::{Pose, Real};
use crate::settings::{DmbdSettings, MAX_MULTIPLIER, Repair};
use crate::world::{Scenario, SuccessCriteria};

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
    /// Goal heading θ_goal (rad; 0 when the goal has none, then no term reads it).
    pub goal_heading: Real,
    /// Whether the goal has a heading the success check tests.
    pub has_goal_heading: bool,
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
    /// Public map: the obstacles as the planning costs see them (grown by the settings'
    /// contact margin).
    pub obstacles: Vec<Obstacle>,
    /// Public map: the obstacles as they are (what the success check tests).
    pub world_obstacles: Vec<Obstacle>,
    /// Public map: elevator zones.
    pub zones: Vec<Zone>,
    /// Broad phase over the obstacles for this robot's footprint.
    pub obstacle_grid: ObstacleGrid,
    /// DMBD's algorithmic settings (how this robot samples, scores and weights).
    pub settings: DmbdSettings,
    /// When this robot's part of a plan succeeds: its goal tolerances (the world's).
    pub success: SuccessCriteria,
    /// Whether the goal has a floor (z) the plan must end on.
    pub goal_has_floor: bool,
    /// Whether the robot has a goal at all.
    pub has_goal: bool,
    /// The robot's own multiplier of its obstacle weights (1 unless the repair phase raised
    /// it after obstacle contacts).
    pub obstacle_scale: Real,
    /// The robot's own multiplier of its goal weights (1 unless the repair phase raised it
    /// after the plan kept missing the goal).
    pub goal_scale: Real,
    /// The robot's own multiplier of its terminal speed terms (a [`Term::Speed`] with a
    /// `last` window, e.g. `arrive`'s; 1 unless the repair phase raised it after the plan
    /// kept ending faster than the world's final-speed tolerance).
    pub speed_scale: Real,
    /// The robot's own multipliers of its collision weight per other robot, by broadcast
    /// index (empty: all 1; the repair phase raises them for robots it keeps touching).
    pub pair_scale: Vec<Real>,
    /// Checks in a row (of the reverse process's contact multipliers) that found this robot
    /// overlapping each other robot, by broadcast index (empty: none yet).
    pub contact_streak: Vec<u32>,
    /// Checks in a row that found it touching an obstacle or a wall.
    pub obstacle_streak: u32,
    /// Poses per control step the world's success check looks at (a world quantity, like
    /// `dt`: [`crate::world::sweep::check_substeps`]); [`Self::check_plan`] tests the poses
    /// between steps at fractions `k / check_substeps`.
    pub check_substeps: usize,
}

/// What [`LocalProblem::check_plan`] found wrong with a robot's part of a plan.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlanCheck {
    /// The final pose is off the goal (or its floor).
    pub goal_missed: bool,
    /// The robot ends faster than the world's final-speed tolerance.
    pub moving: bool,
    /// Broadcast indices of the robots it overlaps at some step (same floor).
    pub robots: Vec<usize>,
    /// It touches an obstacle at some step (or between two).
    pub obstacles: bool,
    /// Its body reaches beyond one of its walls (a `Boundary` with a body part) at some
    /// step, by more than its start or goal already do ([`crate::cost::wall_allowance`]).
    pub outside: bool,
    /// Some contact (with a robot or an obstacle) happens only between two control steps,
    /// where the planning costs look only when their terms are swept.
    pub between_steps: bool,
}

impl PlanCheck {
    /// Whether anything failed.
    pub fn failed(&self) -> bool {
        self.goal_missed || self.moving || self.obstacles || self.outside || !self.robots.is_empty()
    }
}

/// Counts of work done while evaluating candidates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WorkCounts {
    /// Candidate trajectories rolled out.
    pub rollouts: u64,
    /// Single-robot dynamics steps.
    pub rollout_steps: u64,
    /// Robot–robot pair checks that survived culling (per candidate, neighbour and step).
    pub pair_checks: u64,
    /// (Lane group, neighbour, step) triples whose exact checks ran: the neighbour was
    /// within reach of the group's bounding box (lane kernel).
    pub pair_tests: u64,
    /// (Lane group, neighbour, step) triples culled without an exact check, by the
    /// broadcast's grid or the group's bounding box (lane kernel).
    pub pairs_culled: u64,
    /// f32 operations the CPU lane kernels executed, candidate noise included, counted by
    /// [`crate::backend::flops`] (every lane of a group, padded ones too).
    pub flops: u64,
}

impl WorkCounts {
    /// Add another count.
    pub fn add(&mut self, o: &WorkCounts) {
        self.rollouts += o.rollouts;
        self.rollout_steps += o.rollout_steps;
        self.pair_checks += o.pair_checks;
        self.pair_tests += o.pair_tests;
        self.pairs_culled += o.pairs_culled;
        self.flops += o.flops;
    }
}

impl LocalProblem {
    /// Robot `k`'s local problem in a scenario: its own spec and the public map only.
    pub fn from_scenario(sc: &Scenario, k: usize) -> Self {
        let r = &sc.robots[k];
        let margin = sc.settings.contact.margin;
        let obstacles: Vec<Obstacle> = if margin > 0.0 {
            sc.obstacles
                .iter()
                .map(|o| Obstacle {
                    radius: o.radius + margin,
                    ..*o
                })
                .collect()
        } else {
            sc.obstacles.clone()
        };
        LocalProblem {
            index: k,
            name: r.name.clone(),
            dynamics: r.dynamics,
            footprint: r.footprint,
            start: r.start,
            floor: r.floor,
            goal: r.goal.unwrap_or([0.0; 3]),
            goal_heading: r.goal_heading.unwrap_or(0.0),
            has_goal_heading: r.goal_heading.is_some(),
            costs: r.costs.clone(),
            samples: r.samples,
            temperature: r.temperature,
            dt: sc.dt,
            horizon: sc.horizon,
            world_obstacles: sc.obstacles.clone(),
            zones: sc.elevators.clone(),
            obstacle_grid: match r.footprint {
                Footprint::Rect { length, width, .. } => ObstacleGrid::for_box(
                    &obstacles,
                    0.5 * length,
                    0.5 * width,
                    r.footprint.bounding_radius(),
                ),
                Footprint::Circle { radius } => ObstacleGrid::new(&obstacles, radius),
            },
            obstacles,
            settings: sc.settings,
            success: sc.success,
            goal_has_floor: r.goal_has_floor,
            has_goal: r.goal.is_some(),
            obstacle_scale: 1.0,
            goal_scale: 1.0,
            speed_scale: 1.0,
            pair_scale: Vec::new(),
            contact_streak: Vec::new(),
            obstacle_streak: 0,
            check_substeps: crate::world::sweep::check_substeps(sc),
        }
    }

    /// Control dimension m.
    pub fn control_dim(&self) -> usize {
        self.dynamics.control_dim()
    }

    /// The actuator box of the controls, per control dimension (`[limit of u_0, of u_1]`;
    /// a model with one control repeats it).
    pub fn control_limits(&self) -> [Real; 2] {
        match self.dynamics {
            Dynamics::DoubleIntegrator { max_accel, .. }
            | Dynamics::Longitudinal { max_accel, .. } => [max_accel, max_accel],
            Dynamics::Bicycle {
                max_accel,
                max_steer,
                ..
            }
            | Dynamics::ElevatorBicycle {
                max_accel,
                max_steer,
                ..
            } => [max_accel, max_steer],
        }
    }

    /// The candidate clamp of the settings at noise level `sigma`: `Some(limits)` (the
    /// actuator box widened by `k·sigma`) when candidates are clipped.
    pub fn candidate_clip(&self, sigma: Real) -> Option<[Real; 2]> {
        self.settings
            .clip
            .map(|k| self.control_limits().map(|l| l + k * sigma))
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

    /// The model's speed at the end of `controls` (m/s), when the world checks final speeds
    /// (`None` otherwise: no rollout).
    pub fn checked_final_speed(&self, controls: &[Real]) -> Option<Real> {
        self.success.final_speed_tolerance?;
        let last = self.rollout_states(controls).pop().unwrap_or(self.start);
        Some(self.dynamics.speed_sq(&last).sqrt())
    }

    /// The states `x(1) … x(T)` of a control trajectory.
    pub fn rollout_states(&self, controls: &[Real]) -> Vec<State> {
        let mut states = Vec::with_capacity(self.horizon);
        self.dynamics
            .rollout(&self.start, controls, &self.ctx(), &mut states);
        states
    }

    /// Prepare the other robots of a broadcast for this robot's cost: their shared tracks,
    /// the collision weight this robot's own terms give each of them, and the broadcast's
    /// broad phase.
    pub fn neighbours(&self, b: &Broadcast) -> Neighbours {
        self.neighbours_scaled(b, 1.0)
    }

    /// [`Self::neighbours`] for denoising step `step` of `steps`: the collision weights
    /// carry the settings' ramp at that step.
    pub fn neighbours_at_step(&self, b: &Broadcast, step: usize, steps: usize) -> Neighbours {
        self.neighbours_scaled(b, self.settings.collision_scale(step, steps))
    }

    /// [`Self::neighbours`] with every collision weight multiplied by `scale` (the
    /// settings' ramp) and by this robot's own multiplier of each robot.
    pub fn neighbours_scaled(&self, b: &Broadcast, scale: Real) -> Neighbours {
        let mut out = Neighbours {
            list: Vec::with_capacity(b.robots.len().saturating_sub(1)),
            grid: b.grid.clone(),
            slot: vec![u32::MAX; b.robots.len()],
            swept_table: None,
        };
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
        // a moving obstacle that `per_robot` does not name gets the largest weight the robot
        // gives any robot: it never yields
        let careful = per_robot.values().fold(weight, |a, &w| a.max(w));
        for (j, r) in b.robots.iter().enumerate() {
            if j == self.index {
                continue;
            }
            let w =
                per_robot
                    .get(&r.name)
                    .copied()
                    .unwrap_or(if r.moving { careful } else { weight });
            if w == 0.0 {
                continue;
            }
            let mu = self.pair_scale.get(j).copied().unwrap_or(1.0);
            let w = if scale == 1.0 && mu == 1.0 {
                w
            } else {
                w * scale * mu
            };
            let mut n = Neighbour {
                index: j,
                track: r.track.clone(),
                weight: w,
                swept: Vec::new(),
            };
            if swept > 0 {
                n.swept = r
                    .swept_tracks(swept)
                    .into_iter()
                    .map(|track| Neighbour {
                        index: j,
                        track,
                        weight: w,
                        swept: Vec::new(),
                    })
                    .collect();
            }
            out.slot[j] = out.list.len() as u32;
            out.list.push(n);
        }
        if swept > 0 {
            out = out.with_swept_table();
        }
        out
    }

    /// What fails in this robot's part of the plan under the world's success check, judged
    /// from its own poses `x(1) … x(T)` (`own`) and the others' entries of a broadcast:
    /// same-floor overlaps with other robots, obstacle contacts, a final pose off its goal,
    /// and, when the world sets a final-speed tolerance and `final_speed` is given, a final
    /// speed above it. The same exact checks as [`crate::validation::validate`], restricted
    /// to this robot, between control steps too (but for the first interval against other
    /// robots, whose start the broadcast does not hold).
    pub fn check_plan(&self, own: &[Pose], b: &Broadcast, final_speed: Option<Real>) -> PlanCheck {
        let mut out = PlanCheck {
            moving: final_speed.and_then(|v| self.success.at_rest(v)) == Some(false),
            ..Default::default()
        };
        let Some(last) = own.last() else {
            return out;
        };
        if self.has_goal {
            let g = &self.goal;
            let d2 = (last.x - g[0]).powi(2) + (last.y - g[1]).powi(2);
            let tol = self.success.goal_tolerance;
            out.goal_missed = d2 > tol * tol
                || (self.goal_has_floor && (last.z - g[2]).abs() >= self.success.floor_tolerance)
                || (self.has_goal_heading
                    && !crate::math::heading_within(
                        last.theta,
                        self.goal_heading,
                        self.success.heading_tolerance,
                    ));
        }
        let bound = self.footprint.bounding_radius();
        let sub = self.check_substeps;
        for (j, r) in b.robots.iter().enumerate() {
            if j == self.index {
                continue;
            }
            // reference points of touching bodies are at most twice the bounding radii apart
            let reach = 2.0 * (bound + r.footprint.bounding_radius());
            let touches = own.iter().zip(&r.poses).any(|(p, q)| {
                p.same_floor(q)
                    && p.dist_sq(q) <= reach * reach
                    && collide_placed(&self.footprint.place(p), &r.footprint.place(q))
            });
            if touches {
                out.robots.push(j);
                continue;
            }
            // both start at x(1): the interval (0, 1) is not checked against robots (the
            // broadcast has no x(0))
            let between = (1..own.len().min(r.poses.len())).any(|t| {
                own[t].same_floor(&r.poses[t])
                    && crate::world::sweep::between_bodies(
                        (&self.footprint, [&own[t - 1], &own[t]]),
                        (&r.footprint, [&r.poses[t - 1], &r.poses[t]]),
                        sub,
                        reach,
                    )
            });
            if between {
                out.robots.push(j);
                out.between_steps = true;
            }
        }
        out.obstacles = own.iter().any(|p| {
            let placed = self.footprint.place(p);
            self.world_obstacles
                .iter()
                .any(|o| collide_obstacle(&placed, o))
        });
        if !out.obstacles && sub > 1 {
            let start = self.dynamics.pose(&self.start, self.floor);
            let between = std::iter::once(&start)
                .chain(own.iter())
                .zip(own)
                .any(|(p0, p1)| {
                    self.world_obstacles.iter().any(|o| {
                        crate::world::sweep::between_obstacle(
                            &self.footprint,
                            p0,
                            p1,
                            o,
                            sub,
                            bound,
                        )
                    })
                });
            out.obstacles = between;
            out.between_steps |= between;
        }
        if self.costs.iter().any(|t| t.body_overhang_applies()) {
            let start = self.dynamics.pose(&self.start, self.floor);
            let allowed = wall_allowance(
                &self.costs,
                &self.footprint,
                &start,
                self.has_goal.then_some(self.goal),
                self.has_goal_heading.then_some(self.goal_heading),
            );
            out.outside = own
                .iter()
                .any(|p| wall_overhang(&self.costs, &self.footprint, p) > allowed);
        }
        out
    }

    /// Give this robot's collision and obstacle terms at least `k` swept poses per control
    /// step (the repair phase's answer to contacts between steps).
    pub fn sweep_contacts(&mut self, k: usize) {
        for t in &mut self.costs {
            if let Term::RobotCollision { swept, .. } | Term::ObstacleClearance { swept, .. } = t {
                *swept = (*swept).max(k);
            }
        }
    }

    /// Multiply this robot's collision weight of every robot `check` found it overlapping
    /// (of every other robot when `uniform` and it overlaps any), and its obstacle weights
    /// when it touches an obstacle, by `growth` (capped at [`MAX_MULTIPLIER`]); `team` is
    /// the broadcast's size.
    pub fn raise_multipliers(
        &mut self,
        check: &PlanCheck,
        growth: Real,
        uniform: bool,
        team: usize,
    ) {
        if growth == 1.0 {
            return;
        }
        if !check.robots.is_empty() {
            self.pair_scale.resize(team, 1.0);
            let raise = |mu: &mut Real| *mu = raised(*mu, growth);
            if uniform {
                self.pair_scale.iter_mut().for_each(raise);
            } else {
                check
                    .robots
                    .iter()
                    .for_each(|&j| raise(&mut self.pair_scale[j]));
            }
        }
        if check.obstacles || check.outside {
            self.obstacle_scale = raised(self.obstacle_scale, growth);
        }
    }

    /// Count `check`'s contacts into this robot's streaks (a contact absent from `check`
    /// resets its streak; `team` is the broadcast's size) and return the check reduced to
    /// the contacts whose streak has reached `persist`: what the reverse process's
    /// multipliers raise ([`crate::settings::Multipliers::persist`]). Only contacts are
    /// kept; the goal and speed fields are cleared.
    pub fn persistent_contacts(
        &mut self,
        check: &PlanCheck,
        persist: usize,
        team: usize,
    ) -> PlanCheck {
        let persist = persist.max(1) as u32;
        let mut streak = vec![0u32; team];
        for &j in &check.robots {
            if let Some(s) = streak.get_mut(j) {
                *s = self
                    .contact_streak
                    .get(j)
                    .copied()
                    .unwrap_or(0)
                    .saturating_add(1);
            }
        }
        self.contact_streak = streak;
        let touches = check.obstacles || check.outside;
        self.obstacle_streak = if touches {
            self.obstacle_streak.saturating_add(1)
        } else {
            0
        };
        let obstacle = self.obstacle_streak >= persist;
        PlanCheck {
            robots: check
                .robots
                .iter()
                .copied()
                .filter(|&j| self.contact_streak.get(j).is_some_and(|&s| s >= persist))
                .collect(),
            obstacles: obstacle && check.obstacles,
            outside: obstacle && check.outside,
            ..PlanCheck::default()
        }
    }

    /// Divide this robot's collision weight of every robot `yields` admits by `factor`
    /// (never below 1/[`MAX_MULTIPLIER`]; `team` is the broadcast's size): what a robot
    /// does after a repair check that finds it missing its goal while touching no robot
    /// ([`crate::settings::Repair::relax`]), so that its next plan drives into a robot that
    /// blocks it without contact, and the contact makes that robot repair and give way.
    pub fn relax_collisions(&mut self, factor: Real, team: usize, yields: impl Fn(usize) -> bool) {
        if factor == 1.0 {
            return;
        }
        self.pair_scale.resize(team, 1.0);
        for (j, mu) in self.pair_scale.iter_mut().enumerate() {
            if j != self.index && yields(j) {
                *mu = (*mu / factor).max(1.0 / MAX_MULTIPLIER);
            }
        }
    }

    /// The repair's relax after a check ([`Repair::relax`]): when `check` finds this robot
    /// missing its goal while touching no robot (with [`Repair::relax_in_the_way`]: touching
    /// nothing at all, walls included), it divides its collision weights by the factor, of
    /// every other robot or only of those [`Self::in_the_way`] along `own` (its broadcast
    /// poses), never of moving obstacles.
    pub fn relax_if_blocked(
        &mut self,
        check: &PlanCheck,
        repair: &Repair,
        own: &[Pose],
        broadcast: &Broadcast,
    ) {
        let targeted = repair.relax_in_the_way;
        let touches = !check.robots.is_empty() || (targeted && (check.obstacles || check.outside));
        if !check.goal_missed || touches || repair.relax == 1.0 {
            return;
        }
        let in_the_way = targeted.then(|| self.in_the_way(own, broadcast));
        self.relax_robots(repair.relax, broadcast, in_the_way.as_deref());
    }

    /// The multipliers after a repair check: [`Self::raise_multipliers`] by the repair's
    /// growth, then [`Self::relax_if_blocked`]. With [`Repair::relax_in_contact`] (and
    /// [`Repair::relax_in_the_way`]) a robot that misses its goal touching no obstacle and
    /// no wall instead raises only its weights of the robots it touches that are not in
    /// its way, and relaxes its weights of those in its way, touched or not.
    pub fn update_multipliers(
        &mut self,
        check: &PlanCheck,
        repair: &Repair,
        own: &[Pose],
        broadcast: &Broadcast,
    ) {
        let team = broadcast.robots.len();
        let presses = repair.relax_in_contact
            && repair.relax_in_the_way
            && repair.relax != 1.0
            && check.goal_missed
            && !check.obstacles
            && !check.outside
            && !check.robots.is_empty();
        if !presses {
            self.raise_multipliers(check, repair.growth, repair.uniform, team);
            self.relax_if_blocked(check, repair, own, broadcast);
            return;
        }
        // moving obstacles never yield: touching one still raises its weight
        let mut way = self.in_the_way(own, broadcast);
        way.retain(|&j| !broadcast.robots[j].moving);
        let mut others = check.clone();
        others.robots.retain(|j| !way.contains(j));
        self.raise_multipliers(&others, repair.growth, repair.uniform, team);
        self.relax_robots(repair.relax, broadcast, Some(&way));
    }

    /// [`Self::relax_collisions`] of the robots among `only` (every robot when `None`),
    /// moving obstacles never.
    fn relax_robots(&mut self, factor: Real, broadcast: &Broadcast, only: Option<&[usize]>) {
        let yields = |j: usize| {
            !broadcast.robots.get(j).is_some_and(|r| r.moving)
                && only.is_none_or(|w| w.contains(&j))
        };
        self.relax_collisions(factor, broadcast.robots.len(), yields);
    }

    /// Broadcast indices of the robots in this robot's way to its goal: every other entry
    /// with a pose, at some step and on the floor `own` ends on, whose reference point lies
    /// within the two footprints' bounding radii of the straight segment from `own`'s last
    /// pose to the goal (moving obstacles included: the caller decides what yields). Empty
    /// without a goal or a plan. Work: every broadcast pose once.
    pub fn in_the_way(&self, own: &[Pose], broadcast: &Broadcast) -> Vec<usize> {
        let Some(last) = own.last().filter(|_| self.has_goal) else {
            return Vec::new();
        };
        let (gx, gy) = (self.goal[0], self.goal[1]);
        let r = self.footprint.bounding_radius();
        let mut out = Vec::new();
        for (j, e) in broadcast.robots.iter().enumerate() {
            if j == self.index {
                continue;
            }
            let reach = r + e.footprint.bounding_radius();
            let blocks = e.poses.iter().any(|q| {
                q.same_floor(last)
                    && crate::world::sweep::segment_min_dist_sq(
                        (last.x - q.x, last.y - q.y),
                        (gx - q.x, gy - q.y),
                    ) < reach * reach
            });
            if blocks {
                out.push(j);
            }
        }
        out
    }

    /// After a repair round, the multipliers of how the plan ends: its goal weights when
    /// `check` finds it missing the goal, its terminal speed terms' when the plan ends
    /// faster than the final-speed tolerance, each by `growth` (capped at
    /// [`MAX_MULTIPLIER`]; the contact multipliers are [`Self::raise_multipliers`]').
    pub fn raise_end_multipliers(&mut self, check: &PlanCheck, growth: Real) {
        if growth == 1.0 {
            return;
        }
        if check.goal_missed {
            self.goal_scale = raised(self.goal_scale, growth);
        }
        if check.moving {
            self.speed_scale = raised(self.speed_scale, growth);
        }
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
                obstacle_scale: self.obstacle_scale,
                contact: self.settings.contact,
                goal_scale: self.goal_scale,
                speed_scale: self.speed_scale,
                goal_heading: self.goal_heading,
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

/// A repair multiplier `mu` raised by `growth`, capped at [`MAX_MULTIPLIER`].
#[inline]
fn raised(mu: Real, growth: Real) -> Real {
    (mu * growth).min(MAX_MULTIPLIER)
}
