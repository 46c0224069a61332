//! DMBD's algorithmic choices as plain data: the `dmbd` block of a world file and the
//! `--dmbd` flag.
//!
//! [`DmbdSettings`] is what the planner reads (resolved, `Copy`); [`DmbdFile`] is what a
//! user writes: a [`Profile`] to start from and any field to change. The `paper` profile is
//! the authors' algorithm exactly (SPEC §2: fixed temperature on the raw cost, unclipped
//! candidates, 0/1 box contacts, Jacobi updates, no repair) and every comparison with the
//! paper or the baselines uses it; the `scale` profile (the default) is the set of changes
//! measured in `results/scale.md` to solve large teams. Every choice stays local to a robot:
//! it changes how robot k scores and weights its own candidates, never what it can see.

use serde::{Deserialize, Serialize};

use crate::math::Real;

/// A named starting point for the settings.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Profile {
    /// The authors' algorithm (SPEC §2), bit for bit as before the settings existed.
    Paper,
    /// The measured defaults for large teams (`results/scale.md`).
    #[default]
    Scale,
}

/// How a robot turns candidate costs into softmax weights.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Temperature {
    /// `softmax(−cost/λ_k)` with the world's temperature λ_k (the paper).
    Fixed,
    /// λ chosen per robot and step so that the effective sample size `1/Σw²` of its
    /// weights is `ess` candidates (bisection on log λ; ±10 %); with `floor`, never below
    /// the world's λ_k (which then only ever softens weights that would be sharper).
    TargetEss {
        /// Target ESS in candidates, in [1, S_k).
        ess: Real,
        /// Keep λ ≥ λ_k (the world's temperature is a lower bound).
        #[serde(default)]
        floor: bool,
    },
}

impl Temperature {
    /// Check the values; `Err((field, message))` names the bad field under `path`.
    fn validate(&self, path: &str) -> Result<(), (String, String)> {
        match *self {
            Temperature::TargetEss { ess, .. } if !(ess.is_finite() && ess >= 1.0) => Err((
                format!("{path}.ess"),
                format!("must be a finite number ≥ 1, got {ess}"),
            )),
            _ => Ok(()),
        }
    }
}

/// Largest number of Gauss–Seidel colour groups.
pub const MAX_COLOURS: usize = 16;

/// Largest number of repair rounds.
pub const MAX_REPAIR_ROUNDS: usize = 100;

/// Resolved DMBD settings (what the planner reads).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct DmbdSettings {
    /// The profile these settings started from.
    pub profile: Profile,
    /// The weighting rule.
    pub temperature: Temperature,
    /// `Some(k)`: clamp every candidate control (and the initial iterate) to the actuator
    /// box of the robot's model widened by `k·σ_i` at step i, so the iterate never drifts
    /// so far past a limit that the step's noise cannot bring the control back into play
    /// (0: the box itself). `None`: unclipped (the paper).
    pub clip: Option<Real>,
    /// Multipliers `[first, last]` of the robot–robot collision weights at the first and
    /// the last denoising step, geometric in between (`[1, 1]`: the world's weights, the
    /// paper).
    pub collision_ramp: [Real; 2],
    /// Gauss–Seidel colour groups: robot k updates in sub-round `k mod colours` of each
    /// denoising step, against a broadcast that already holds the robots of the earlier
    /// sub-rounds (1: every robot against the previous step's broadcast, the paper's
    /// Jacobi update).
    pub colours: usize,
    /// The repair phase after the reverse process (no rounds: none, the paper).
    pub repair: Repair,
    /// How the planning costs measure contacts (validation never changes).
    pub contact: Contact,
    /// Multipliers a robot raises during the reverse process for the contacts it sees in
    /// the broadcast (none: the world's weights throughout, the paper).
    pub multipliers: Multipliers,
}

/// Contact multipliers during the reverse process: from the step at fraction `start` of
/// the schedule on, every `every` steps each robot checks its own broadcast trajectory
/// against the others' (and the obstacles) and multiplies its collision weight of every
/// robot it overlaps, and its obstacle weights when it touches one, by `growth`, up to
/// [`MAX_MULTIPLIER`] (augmented-Lagrangian style, each robot on its own, from public
/// information only). `every = 0`: never.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Multipliers {
    /// Steps between checks (0: no multipliers).
    pub every: usize,
    /// Fraction of the schedule before the first check, in [0, 1).
    #[serde(default)]
    pub start: Real,
    /// Factor per check with a contact (≥ 1).
    #[serde(default = "one")]
    pub growth: Real,
    /// Checks in a row that must each see a contact (with the same robot, or with an
    /// obstacle or wall) before its weight rises (≥ 1; 1: every check that sees it), so
    /// that contacts the reverse process resolves on its own leave the weights alone.
    #[serde(default = "one_count")]
    pub persist: usize,
}

impl Default for Multipliers {
    fn default() -> Self {
        Multipliers {
            every: 0,
            start: 0.0,
            growth: 1.0,
            persist: 1,
        }
    }
}

impl Multipliers {
    /// Whether robots check and raise their multipliers after denoising step `step` (0-based)
    /// of `steps`.
    pub fn due(&self, step: usize, steps: usize) -> bool {
        self.every > 0
            && self.growth != 1.0
            && step as Real >= self.start * steps as Real
            && (step + 1).is_multiple_of(self.every)
    }
}

/// How a robot's planning costs measure contacts; the success check is always the exact
/// geometry.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Contact {
    /// Penalties that keep growing with penetration: a box–box contact costs
    /// `1 + depth / w` instead of 1 (depth: the smallest overlap of the separating-axis
    /// test, `w` the smaller half width), and an obstacle (or a disc against a box) whose
    /// centre is inside the body adds `e·(2r + e)` for an inside depth `e` to the `r²` it
    /// saturated at. `false`: the paper's 0/1 box contacts and saturating clearances.
    #[serde(default)]
    pub depth: bool,
    /// Clearance margin (m) in the planning costs only: obstacles are grown by it, disc
    /// pairs get it as extra buffer, a disc and a box count within it, and box pairs count
    /// when their separating-axis gap is below it. 0: none (the paper).
    #[serde(default)]
    pub margin: Real,
}

/// The repair phase: after the last denoising step, every robot checks its own part of the
/// plan against the broadcast (the world's success check restricted to it: contacts with
/// robots and obstacles, its walls, its goal); those that fail run the last `steps` steps of the
/// schedule again from their plan (clamped to the actuator box, so the noise acts on every
/// control) while the others keep theirs. A round ends with a new check; the phase ends
/// when no robot fails or after `rounds` rounds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Repair {
    /// Rounds at most (0: no repair).
    pub rounds: usize,
    /// Denoising steps per round: the schedule's last `steps` (noise from σ at index
    /// `steps` down to σ_1).
    pub steps: usize,
    /// After each check, a robot multiplies its collision weight of every robot it still
    /// overlaps, its obstacle weights (walls included) when it still touches an obstacle or
    /// crosses a wall, its goal weights when it still misses its goal, and its terminal
    /// speed terms' weights when its plan still ends faster than the final-speed tolerance,
    /// by this factor (≥ 1; 1: the weights stay;
    /// augmented-Lagrangian style, each robot on its own), up to [`MAX_MULTIPLIER`].
    #[serde(default = "one")]
    pub growth: Real,
    /// In a robot–robot conflict only one of the two robots repairs: the one with the
    /// higher index in even rounds, the lower in odd rounds (robot ids are public, so each
    /// robot decides alone); robots that miss their goal, touch an obstacle or cross a wall
    /// always repair. `false`: both repair.
    #[serde(default)]
    pub yield_by_index: bool,
    /// One collision multiplier for every other robot instead of one per touched robot: a
    /// robot that still overlaps any robot raises its collision weight of all of them, so
    /// that a repair cannot dodge one neighbour by driving into another whose weight never
    /// grew. `false`: per touched robot.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub uniform: bool,
    /// A robot whose check finds a contact only between two control steps (which step-wise
    /// costs cannot see) plans its next rounds with this many swept poses per step in its
    /// collision and obstacle terms (`swept` of [`crate::cost::Term`]; at least the term's
    /// own; 0: never swept). Absent from a world file: [`REPAIR_SWEPT`].
    #[serde(default = "repair_swept")]
    pub swept: usize,
    /// End the phase early when this many checks in a row found no fewer failing robots
    /// than the fewest of the checks before them (a repair that stopped converging), with
    /// the plan of the last round. 0: run every round.
    #[serde(default, skip_serializing_if = "crate::cost::is_zero")]
    pub patience: usize,
    /// When this many checks in a row (since the phase began or the last such restart)
    /// found no fewer failing robots than the fewest of the checks before them, every
    /// robot, passing or not, repairs the next round from the schedule's first noise level
    /// (M − 1), keeping every multiplier it has raised: a stalled team re-plans together,
    /// with what its contacts taught it, where the robots whose checks pass would
    /// otherwise hold plans the failing ones cannot get around. 0: never.
    #[serde(default, skip_serializing_if = "crate::cost::is_zero")]
    pub restart_stalled: usize,
    /// After every `deepen` rounds in a row that a robot has to repair, its next round
    /// restarts from twice the noise level index of the one before (`steps`, 2·`steps`,
    /// 4·`steps`, … up to the schedule's M − 1); a robot that does not repair a round
    /// starts again from `steps`. Each robot counts its own rounds, so a robot whose plan
    /// small corrections cannot mend (a detour around an obstacle pair too close to pass
    /// between) gets more noise while the others stay shallow. A round runs as many steps
    /// as its deepest robot; a shallower one joins when the noise reaches its level.
    /// 0: every round restarts at `steps`.
    #[serde(default, skip_serializing_if = "crate::cost::is_zero")]
    pub deepen: usize,
    /// Count the rounds toward [`Repair::deepen`] while the robot's own check fails,
    /// whether it repairs that round or yields (under [`Repair::yield_by_index`] a robot in
    /// a robot–robot conflict repairs every other round, so its rounds in a row of
    /// repairing never pass 1 and it never deepens). `false`: only rounds in a row that it
    /// repairs count.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub deepen_while_failing: bool,
    /// Sweep at the success check's resolution: a robot that touches between steps plans
    /// its next rounds with at least as many swept poses per step as the check tests
    /// between two steps (the world's check substeps − 1,
    /// [`crate::world::sweep::check_substeps`]), so that no pose the check finds touching
    /// lies between two poses its costs score. `false`: exactly [`Repair::swept`].
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub sweep_as_check: bool,
    /// The weighting rule of the repair rounds: from the first repair check on, every
    /// robot weights its candidates by this rule instead of the main phase's
    /// ([`DmbdSettings::temperature`]; `results/scale.md` measures `Fixed` here after an
    /// adapted main phase). `None`: the main phase's rule throughout.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub temperature: Option<Temperature>,
    /// After each check, a robot that still misses its goal while touching no robot
    /// divides its collision weight of every other robot (moving obstacles excepted: they
    /// never yield) by this factor (≥ 1; 1: never), down to 1/[`MAX_MULTIPLIER`]. A robot
    /// whose own check passes never repairs, so one that blocks another without touching
    /// it (parked in its lane) stays; with its weight relaxed the blocked robot plans
    /// through it, the contact makes the blocker repair and give way, and the contact
    /// raises the weight again by [`Repair::growth`].
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub relax: Real,
    /// Target the relax: only a robot that touches nothing (no robot, no obstacle, no wall)
    /// and still misses its goal relaxes, and only its weights of the robots in its way
    /// ([`crate::problem::LocalProblem::in_the_way`]: those whose broadcast trajectory
    /// comes, at some step, within reach of the straight segment from the robot's last pose
    /// to its goal), so that a robot blocked by one parked car does not also drive into the
    /// team around it, nor press a neighbour against an obstacle it is fighting itself.
    /// `false`: every robot that touches no robot, of every other robot.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub relax_in_the_way: bool,
    /// With [`Repair::relax_in_the_way`]: contact with the robots in its way no longer
    /// stops the relax. A robot that misses its goal touching no obstacle and no wall
    /// relaxes its weights of the robots in its way whether it touches them or not, and
    /// does not raise them for touching them (its contacts with other robots still raise
    /// those), so that it keeps pressing on the robot in its way until that robot gives way
    /// instead of backing off at every contact and relaxing again once clear.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub relax_in_contact: bool,
}

impl Repair {
    /// Whether the repair phase has stopped converging: the last [`Repair::patience`]
    /// entries of `failing` (robots failing their check, one entry per check, oldest
    /// first) are none below the fewest of the earlier entries.
    pub fn stalled(&self, failing: &[usize]) -> bool {
        stalled_for(self.patience, failing)
    }

    /// Whether the team re-plans together next round ([`Repair::restart_stalled`]):
    /// `failing` as in [`Self::stalled`], from the phase's first check or the one after the
    /// last restart on.
    pub fn restarts(&self, failing: &[usize]) -> bool {
        stalled_for(self.restart_stalled, failing)
    }

    /// The noise level index a robot restarts its round from when this round is the
    /// `streak`-th in a row it repairs (1: the first), on a schedule of `reverse` steps:
    /// [`Repair::steps`] doubled once per [`Repair::deepen`] rounds before this one, at
    /// most `reverse`.
    pub fn depth(&self, streak: usize, reverse: usize) -> usize {
        let base = self.steps.min(reverse);
        if self.deepen == 0 || streak == 0 {
            return base;
        }
        let doublings = ((streak - 1) / self.deepen).min(usize::BITS as usize - 1) as u32;
        base.saturating_mul(1usize << doublings).min(reverse)
    }

    /// The rounds in a row that deepen a robot ([`Repair::depth`]'s `streak`) when it has
    /// repaired the last `repaired` rounds in a row and failed the last `failed` checks in a
    /// row: `repaired`, or with [`Repair::deepen_while_failing`] the longer of the two.
    pub fn deepening_rounds(&self, repaired: usize, failed: usize) -> usize {
        if self.deepen_while_failing {
            repaired.max(failed)
        } else {
            repaired
        }
    }

    /// The swept poses per step a robot that touched between steps plans its next rounds
    /// with, when the world's check tests `check_substeps − 1` poses between two steps:
    /// [`Repair::swept`], raised to the check's count with [`Repair::sweep_as_check`] (at
    /// most [`MAX_SWEPT`]); 0 when `swept` is 0.
    pub fn swept_poses(&self, check_substeps: usize) -> usize {
        if self.swept == 0 || !self.sweep_as_check {
            return self.swept;
        }
        self.swept
            .max(check_substeps.saturating_sub(1))
            .min(MAX_SWEPT)
    }

    /// The most steps one round can run on a schedule of `reverse` steps.
    pub fn max_round_steps(&self, reverse: usize) -> usize {
        if self.deepen == 0 && self.restart_stalled == 0 {
            self.steps.min(reverse)
        } else {
            reverse
        }
    }

    /// The most denoising steps a run can take on a schedule of `reverse` steps: the
    /// schedule and every repair round at its longest.
    pub fn max_run_steps(&self, reverse: usize) -> usize {
        reverse + self.rounds * self.max_round_steps(reverse)
    }
}

/// Largest swept count a cost term or the repair phase may ask for (poses per step).
pub const MAX_SWEPT: usize = 64;

/// The `scale` profile's [`Repair::swept`].
pub const REPAIR_SWEPT: usize = 3;

fn repair_swept() -> usize {
    REPAIR_SWEPT
}

impl Default for Repair {
    fn default() -> Self {
        Repair {
            rounds: 0,
            steps: 0,
            growth: 1.0,
            yield_by_index: false,
            uniform: false,
            swept: 0,
            patience: 0,
            restart_stalled: 0,
            deepen: 0,
            deepen_while_failing: false,
            sweep_as_check: false,
            temperature: None,
            relax: 1.0,
            relax_in_the_way: false,
            relax_in_contact: false,
        }
    }
}

fn one() -> Real {
    1.0
}

/// Whether the last `p` entries of `failing` are none below the fewest of the earlier ones
/// (never when `p` is 0 or there are no earlier entries).
fn stalled_for(p: usize, failing: &[usize]) -> bool {
    if p == 0 || failing.len() <= p {
        return false;
    }
    let (before, last) = failing.split_at(failing.len() - p);
    let best = before.iter().copied().min().unwrap_or(usize::MAX);
    last.iter().all(|&n| n >= best)
}

fn one_count() -> usize {
    1
}

fn is_one(v: &Real) -> bool {
    *v == 1.0
}

/// Largest weight multiplier the repair phase reaches.
pub const MAX_MULTIPLIER: Real = 1e4;

impl DmbdSettings {
    /// The settings of a profile.
    pub fn of(profile: Profile) -> Self {
        match profile {
            Profile::Paper => DmbdSettings {
                profile,
                temperature: Temperature::Fixed,
                clip: None,
                collision_ramp: [1.0, 1.0],
                colours: 1,
                repair: Repair::default(),
                contact: Contact::default(),
                multipliers: Multipliers::default(),
            },
            Profile::Scale => DmbdSettings {
                profile,
                temperature: Temperature::TargetEss {
                    ess: 5.0,
                    floor: true,
                },
                clip: None,
                collision_ramp: [1.0, 1.0],
                colours: 1,
                repair: Repair {
                    rounds: 30,
                    steps: 30,
                    growth: 3.0,
                    yield_by_index: true,
                    uniform: false,
                    swept: REPAIR_SWEPT,
                    patience: 0,
                    restart_stalled: 0,
                    deepen: 2,
                    deepen_while_failing: true,
                    sweep_as_check: false,
                    temperature: None,
                    relax: 3.0,
                    relax_in_the_way: true,
                    relax_in_contact: false,
                },
                contact: Contact {
                    depth: true,
                    margin: 0.0,
                },
                multipliers: Multipliers::default(),
            },
        }
    }

    /// The paper's algorithm.
    pub fn paper() -> Self {
        Self::of(Profile::Paper)
    }

    /// Whether these are exactly the paper's settings.
    pub fn is_paper(&self) -> bool {
        *self == Self::paper()
    }

    /// The choices that differ from the paper's, by field name (empty for the paper
    /// profile): what a reader needs to know of a plan that did not use it.
    pub fn differences(&self) -> Vec<&'static str> {
        let p = Self::paper();
        let mut v = Vec::new();
        if self.temperature != p.temperature {
            v.push("temperature");
        }
        if self.clip != p.clip {
            v.push("clip");
        }
        if self.collision_ramp != p.collision_ramp {
            v.push("collision_ramp");
        }
        if self.colours != p.colours {
            v.push("colours");
        }
        if self.repair != p.repair {
            v.push("repair");
        }
        if self.contact != p.contact {
            v.push("contact");
        }
        if self.multipliers != p.multipliers {
            v.push("multipliers");
        }
        v
    }

    /// Apply what `f` sets (its profile, if any, first; then each field it gives).
    pub fn apply(&mut self, f: &DmbdFile) {
        if let Some(p) = f.profile {
            *self = Self::of(p);
        }
        if let Some(t) = f.temperature {
            self.temperature = t;
        }
        if let Some(c) = f.clip {
            self.clip = c;
        }
        if let Some(r) = f.collision_ramp {
            self.collision_ramp = r;
        }
        if let Some(c) = f.colours {
            self.colours = c;
        }
        if let Some(r) = f.repair {
            self.repair = r;
        }
        if let Some(c) = f.contact {
            self.contact = c;
        }
        if let Some(m) = f.multipliers {
            self.multipliers = m;
        }
    }

    /// Check the values; `Err((field, message))` names the bad field.
    pub fn validate(&self) -> Result<(), (String, String)> {
        self.temperature.validate("temperature")?;
        if let Some(t) = &self.repair.temperature {
            t.validate("repair.temperature")?;
        }
        if let Some(k) = self.clip
            && !(k.is_finite() && k >= 0.0)
        {
            return Err((
                "clip".into(),
                format!("must be a finite number ≥ 0, got {k}"),
            ));
        }
        if !(self.contact.margin.is_finite() && self.contact.margin >= 0.0) {
            return Err((
                "contact.margin".into(),
                format!("must be a finite number ≥ 0, got {}", self.contact.margin),
            ));
        }
        let m = &self.multipliers;
        if !(m.growth.is_finite() && m.growth >= 1.0) {
            return Err((
                "multipliers.growth".into(),
                format!("must be a finite number ≥ 1, got {}", m.growth),
            ));
        }
        if !(m.start.is_finite() && (0.0..1.0).contains(&m.start)) {
            return Err((
                "multipliers.start".into(),
                format!("must be in [0, 1), got {}", m.start),
            ));
        }
        if m.persist == 0 {
            return Err((
                "multipliers.persist".into(),
                "must be at least 1, got 0".into(),
            ));
        }
        if self.repair.rounds > MAX_REPAIR_ROUNDS {
            return Err((
                "repair.rounds".into(),
                format!(
                    "must be at most {MAX_REPAIR_ROUNDS}, got {}",
                    self.repair.rounds
                ),
            ));
        }
        if !(self.repair.growth.is_finite() && self.repair.growth >= 1.0) {
            return Err((
                "repair.growth".into(),
                format!("must be a finite number ≥ 1, got {}", self.repair.growth),
            ));
        }
        if !(self.repair.relax.is_finite() && self.repair.relax >= 1.0) {
            return Err((
                "repair.relax".into(),
                format!("must be a finite number ≥ 1, got {}", self.repair.relax),
            ));
        }
        if self.repair.swept > MAX_SWEPT {
            return Err((
                "repair.swept".into(),
                format!("must be at most {}, got {}", MAX_SWEPT, self.repair.swept),
            ));
        }
        if self.repair.rounds > 0 && self.repair.steps == 0 {
            return Err(("repair.steps".into(), "must be ≥ 1 when rounds > 0".into()));
        }
        if !(1..=MAX_COLOURS).contains(&self.colours) {
            return Err((
                "colours".into(),
                format!("must be in 1..={MAX_COLOURS}, got {}", self.colours),
            ));
        }
        if !self
            .collision_ramp
            .iter()
            .all(|r| r.is_finite() && *r > 0.0)
        {
            return Err((
                "collision_ramp".into(),
                format!(
                    "must be two finite numbers > 0, got {:?}",
                    self.collision_ramp
                ),
            ));
        }
        Ok(())
    }

    /// The settings a networked plan runs (robots as processes over zenoh): the per-robot
    /// parts (temperature, clamp, collision ramp, contact model) as they are; the parts
    /// that need the team's own loop (colour groups, the repair phase, contact multipliers)
    /// switched off. Also returns the names of what was switched off.
    pub fn networked(&self) -> (Self, Vec<&'static str>) {
        let mut s = *self;
        let mut off = Vec::new();
        if s.colours != 1 {
            s.colours = 1;
            off.push("colours");
        }
        if s.repair.rounds > 0 {
            s.repair = Repair::default();
            off.push("repair");
        }
        if s.multipliers.every > 0 && s.multipliers.growth != 1.0 {
            s.multipliers = Multipliers::default();
            off.push("multipliers");
        }
        (s, off)
    }

    /// The collision-weight multiplier at denoising step `step` of `steps`.
    pub fn collision_scale(&self, step: usize, steps: usize) -> Real {
        let [a, b] = self.collision_ramp;
        if a == b || steps < 2 {
            return a;
        }
        let f = step.min(steps - 1) as Real / (steps - 1) as Real;
        a * (b / a).powf(f)
    }
}

impl Default for DmbdSettings {
    fn default() -> Self {
        Self::of(Profile::default())
    }
}

/// The `dmbd` block of a world file (written `Dmbd(...)` or `(...)`), and the text of the
/// `--dmbd` flag: every field optional; `profile` (default `scale`) first, then each field
/// given replaces the profile's value.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename = "Dmbd")]
pub struct DmbdFile {
    /// Profile to start from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub profile: Option<Profile>,
    /// Weighting rule.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub temperature: Option<Temperature>,
    /// Candidate clamp: `Some(k)` (the box widened by k·σ), or `None` (unclipped).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clip: Option<Option<Real>>,
    /// Final collision-weight multiplier.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub collision_ramp: Option<[Real; 2]>,
    /// Gauss–Seidel colour groups.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub colours: Option<usize>,
    /// The repair phase.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub repair: Option<Repair>,
    /// How planning costs measure contacts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contact: Option<Contact>,
    /// Contact multipliers during the reverse process.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub multipliers: Option<Multipliers>,
}

impl DmbdFile {
    /// Lay `over` on top of `self` (the `--dmbd` flag over the world's block): a profile in
    /// `over` replaces the whole block, otherwise each field `over` gives replaces this one.
    pub fn merge(&mut self, over: &DmbdFile) {
        if over.profile.is_some() {
            *self = *over;
            return;
        }
        if over.temperature.is_some() {
            self.temperature = over.temperature;
        }
        if over.clip.is_some() {
            self.clip = over.clip;
        }
        if over.collision_ramp.is_some() {
            self.collision_ramp = over.collision_ramp;
        }
        if over.colours.is_some() {
            self.colours = over.colours;
        }
        if over.repair.is_some() {
            self.repair = over.repair;
        }
        if over.contact.is_some() {
            self.contact = over.contact;
        }
        if over.multipliers.is_some() {
            self.multipliers = over.multipliers;
        }
    }
}

/// Parse the RON text of the `--dmbd` flag (the `dmbd` block's syntax, with or without
/// the `Dmbd` name); the error says where the text is wrong.
pub fn parse_flag(text: &str) -> Result<DmbdFile, String> {
    ron::Options::default()
        .with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
        .from_str(text)
        .map_err(|e: ron::error::SpannedError| {
            format!(
                "--dmbd {text:?}: column {}: {} (fields: profile, temperature, clip, collision_ramp, colours, repair, contact, multipliers)",
                e.span.start.col, e.code
            )
        })
}

/// The canonical RON text of a settings block (what a bench records as the `--dmbd`
/// override: equal settings give equal text).
pub fn canonical(f: &DmbdFile) -> String {
    ron::Options::default()
        .with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
        .to_string(f)
        .expect("settings always serialise")
}

/// Weights below `e^(−ESS_CUTOFF)` of the best count as 0 in [`ess_at`], as they do in
/// the f32 softmax (where `e^(−103)` already underflows): candidates that far above the
/// best never change an effective sample size, whether their costs are exact or cut short.
pub const ESS_CUTOFF: f64 = 120.0;

/// Effective sample size `1/Σw²` of `softmax(−(c − best)/λ)` over the finite costs `c`
/// (weights below `e^(−ESS_CUTOFF)` count as 0).
pub fn ess_at(costs: &[Real], best: Real, temperature: Real) -> Real {
    let (mut s1, mut s2) = (0.0f64, 0.0f64);
    let inv = 1.0 / temperature as f64;
    for &c in costs {
        if c.is_finite() {
            let x = ((c - best) as f64) * inv;
            if x <= ESS_CUTOFF {
                let e = (-x).exp();
                s1 += e;
                s2 += e * e;
            }
        }
    }
    if s2 > 0.0 {
        (s1 * s1 / s2) as Real
    } else {
        1.0
    }
}

/// Candidates the temperature search looks at first: the lowest costs only (a candidate
/// past them has a weight below `e^(−30)` of the best at the temperatures that give the
/// small targets the settings use; the result is checked against all costs).
const ESS_SEARCH: usize = 64;

/// The temperature whose softmax weights over the finite `costs` have an effective sample
/// size of `target` (within about 10 %): bisection on log λ over the lowest
/// `ESS_SEARCH` (64) costs, bracketed by their spread, then checked on all of them (and
/// searched on all when the check fails). Costs that are all equal give `fallback`; a
/// target above what the costs allow gives the softest λ of the bracket. `scratch` is
/// reused between calls.
pub fn temperature_for_ess(
    costs: &[Real],
    target: Real,
    fallback: Real,
    scratch: &mut Vec<Real>,
) -> Real {
    if costs.len() > ESS_SEARCH && target * 4.0 < ESS_SEARCH as Real {
        scratch.clear();
        scratch.extend_from_slice(costs);
        scratch.select_nth_unstable_by(ESS_SEARCH - 1, |a, b| a.total_cmp(b));
        scratch.truncate(ESS_SEARCH);
        let lam = search_ess(scratch, target, fallback);
        let best = scratch.iter().copied().fold(Real::INFINITY, Real::min);
        if (ess_at(costs, best, lam) - target).abs() <= 0.1 * target {
            return lam;
        }
    }
    search_ess(costs, target, fallback)
}

/// Bisection on log λ for [`temperature_for_ess`] over finite `costs`.
fn search_ess(costs: &[Real], target: Real, fallback: Real) -> Real {
    let mut best = Real::INFINITY;
    let mut worst = Real::NEG_INFINITY;
    for &c in costs {
        best = best.min(c);
        worst = worst.max(c);
    }
    let spread = worst - best;
    if !(spread > 0.0 && spread.is_finite()) {
        // every weight equal: the ESS is the count whatever λ is
        return fallback;
    }
    // ESS → 1 as λ → 0 (one best) and → #costs as λ → ∞: bracket within the spread
    let (mut lo, mut hi) = ((spread * 1e-7).ln(), (spread * 1e3).ln());
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        let e = ess_at(costs, best, mid.exp());
        if (e - target).abs() <= 0.1 * target {
            return mid.exp();
        }
        if e < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (0.5 * (lo + hi)).exp()
}

#[cfg(test)]
mod tests;
