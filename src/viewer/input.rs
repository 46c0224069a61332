//! What the viewer draws ([`ViewerInput`]) and how it is read back from a saved
//! `report.json` ([`ViewerInput::from_report_json`]).
//!
//! The optional pieces, [`ViewerExecution`] (a rapier2d execution of the plan) and
//! [`ViewerCycle`] (the plans of closed-loop replanning cycles), are plain data so the
//! modules that produce them fill them from their own types.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::ViewerError;
use super::scene::{History, Scene};
use crate::math::Real;
use crate::validation::Contact;

/// Headline facts shown above the drawing.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PageMeta {
    /// World name.
    pub world: String,
    /// Planner name.
    pub planner: String,
    /// Planner seed.
    pub seed: u64,
    /// Model validation passed.
    pub success: bool,
    /// Planning wall time (s).
    pub planning_time_s: f64,
}

/// A contact found by model validation of the plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanContact {
    /// First robot (name).
    pub a: String,
    /// Other robot's name, or `obstacle[i]`.
    pub b: String,
    /// First colliding step.
    pub first_step: usize,
    /// Colliding steps.
    pub steps: usize,
}

impl From<&Contact> for PlanContact {
    fn from(c: &Contact) -> Self {
        PlanContact {
            a: c.a.clone(),
            b: c.b.clone(),
            first_step: c.first_step,
            steps: c.steps,
        }
    }
}

/// A contact seen while executing the plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExecutionContact {
    /// First robot (name).
    pub a: String,
    /// Other robot's name, or an obstacle's name (e.g. `obstacle 3`).
    pub b: String,
    /// `robot_robot` or `robot_obstacle`.
    pub kind: String,
    /// Time of the first touch (s).
    pub first_time_s: Real,
    /// Control step of the first touch.
    pub first_step: usize,
    /// How long the contact lasted (s).
    pub duration_s: Real,
    /// Deepest penetration (m).
    pub max_depth: Real,
    /// Where it first happened, `[x, y]` (m).
    pub position: [Real; 2],
}

/// An executed run of the plan, to overlay on the planned one.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ViewerExecution {
    /// How it was executed (free text, e.g. `open_loop`).
    #[serde(default)]
    pub mode: String,
    /// The execution's verdict.
    #[serde(default)]
    pub success: bool,
    /// Per robot: poses `[x, y, theta, z]` per control step (`T + 1` entries, more when a
    /// closed loop ran past T).
    pub poses: Vec<Vec<[Real; 4]>>,
    /// Contacts during execution.
    #[serde(default)]
    pub contacts: Vec<ExecutionContact>,
    /// Where each moving obstacle really was, `[x, y]` per control step (empty: none).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub moving_obstacles: Vec<Vec<[Real; 2]>>,
}

/// One closed-loop replanning cycle: the plan made at `start_step`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ViewerCycle {
    /// Control step at which this cycle's plan starts.
    pub start_step: usize,
    /// Per robot: the cycle's planned poses `[x, y, theta, z]` from `start_step` on.
    pub poses: Vec<Vec<[Real; 4]>>,
}

/// Everything one page shows.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewerInput {
    /// Headline.
    pub meta: PageMeta,
    /// The world and the planned poses.
    pub scene: Scene,
    /// Contacts of the plan (model validation).
    pub contacts: Vec<PlanContact>,
    /// The denoising process, if it was kept.
    pub history: Option<History>,
    /// An execution of the plan, if one ran.
    pub execution: Option<ViewerExecution>,
    /// Replanning cycles (empty: none).
    pub cycles: Vec<ViewerCycle>,
}

/// The fields of `report.json` the viewer reads (everything else is ignored).
#[derive(Deserialize)]
struct SavedReport {
    world: String,
    planner: String,
    #[serde(default)]
    seed: u64,
    #[serde(default)]
    success: bool,
    #[serde(default)]
    planning_time_s: f64,
    scene: Option<Scene>,
    #[serde(default)]
    history: Option<History>,
    #[serde(default)]
    collisions: Option<SavedCollisions>,
    #[serde(default)]
    execution: Option<serde_json::Value>,
    #[serde(default)]
    replanning: Option<SavedReplanning>,
}

#[derive(Deserialize)]
struct SavedReplanning {
    #[serde(default)]
    cycles: Vec<ViewerCycle>,
}

#[derive(Deserialize)]
struct SavedCollisions {
    #[serde(default)]
    contacts: Vec<PlanContact>,
}

impl ViewerInput {
    /// Read the input back from the text of a saved `report.json` (`path` names it in
    /// errors). An `execution` section that does not have the viewer's shape is left out
    /// with a warning (the second value) rather than failing the page.
    pub fn from_report_json(
        text: &str,
        path: &Path,
    ) -> Result<(ViewerInput, Vec<String>), ViewerError> {
        let r: SavedReport = serde_json::from_str(text).map_err(|e| ViewerError::Json {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let scene = r.scene.ok_or_else(|| ViewerError::NoScene {
            path: path.to_path_buf(),
        })?;
        let mut warnings = Vec::new();
        let execution = match r.execution {
            None | Some(serde_json::Value::Null) => None,
            Some(v) => match serde_json::from_value::<ViewerExecution>(v) {
                Ok(x) => Some(x),
                Err(e) => {
                    warnings.push(format!(
                        "{}: the `execution` section is not drawn: {e}",
                        path.display()
                    ));
                    None
                }
            },
        };
        let input = ViewerInput {
            meta: PageMeta {
                world: r.world,
                planner: r.planner,
                seed: r.seed,
                success: r.success,
                planning_time_s: r.planning_time_s,
            },
            scene,
            contacts: r.collisions.map(|c| c.contacts).unwrap_or_default(),
            history: r.history,
            execution,
            cycles: r.replanning.map(|p| p.cycles).unwrap_or_default(),
        };
        input.check().map_err(|why| ViewerError::Inconsistent {
            path: path.to_path_buf(),
            why,
        })?;
        Ok((input, warnings))
    }

    /// Whether the pieces agree with each other (robot counts, trajectory lengths).
    pub fn check(&self) -> Result<(), String> {
        let n = self.scene.robots.len();
        if self.scene.poses.len() != n {
            return Err(format!(
                "scene has {n} robots but {} planned trajectories",
                self.scene.poses.len()
            ));
        }
        let steps = self.scene.poses.first().map_or(0, |p| p.len());
        if steps == 0 {
            return Err("the planned trajectories are empty".into());
        }
        if let Some(k) = self.scene.poses.iter().position(|p| p.len() != steps) {
            return Err(format!(
                "robot {k} has {} planned poses, robot 0 has {steps}",
                self.scene.poses[k].len()
            ));
        }
        if let Some(h) = &self.history {
            for s in &h.steps {
                if s.poses.len() != n || s.poses.iter().any(|p| p.is_empty()) {
                    return Err(format!(
                        "history step {} does not hold a trajectory per robot",
                        s.step
                    ));
                }
            }
        }
        if let Some(x) = &self.execution
            && (x.poses.len() != n || x.poses.iter().any(|p| p.is_empty()))
        {
            return Err(format!(
                "execution holds {} trajectories for {n} robots",
                x.poses.len()
            ));
        }
        for (i, c) in self.cycles.iter().enumerate() {
            if c.poses.len() != n {
                return Err(format!(
                    "replanning cycle {i} holds {} trajectories for {n} robots",
                    c.poses.len()
                ));
            }
        }
        Ok(())
    }
}
