//! Robot dynamics models (SPEC §5): one step, rollouts, and the state ↔ pose mapping.
//!
//! States and controls are fixed-size arrays ([`State`], [`Control`]) padded with zeros, so
//! the hot loops never allocate; [`Dynamics::state_dim`] / [`Dynamics::control_dim`] say how
//! many entries are meaningful. Clipping follows the reference exactly: the control is
//! clipped to its box, the velocity is clipped at the *start* of the step, and the stored
//! next velocity is not clipped.

use serde::{Deserialize, Serialize};

use crate::geometry::{Footprint, Zone};
use crate::math::{Pose, Real};

/// Largest state dimension of any model.
pub const MAX_STATE: usize = 5;
/// Largest control dimension of any model.
pub const MAX_CONTROL: usize = 2;
/// A state, zero-padded to [`MAX_STATE`].
pub type State = [Real; MAX_STATE];
/// A control, zero-padded to [`MAX_CONTROL`].
pub type Control = [Real; MAX_CONTROL];

/// A dynamics model with its parameters (units: m, s, rad).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Dynamics {
    /// Point mass. State `(px, py, vx, vy)`, control `(ax, ay)`; each component clipped.
    DoubleIntegrator {
        /// Acceleration clip per component (m/s²).
        max_accel: Real,
        /// Velocity clip per component (m/s).
        max_speed: Real,
    },
    /// Kinematic bicycle. State `(x, y, θ, v)`, control `(a, δ)`.
    Bicycle {
        /// Wheelbase L (m).
        wheelbase: Real,
        /// Acceleration clip (m/s²).
        max_accel: Real,
        /// Steering clip (rad).
        max_steer: Real,
        /// Speed clip (m/s).
        max_speed: Real,
    },
    /// Kinematic bicycle that climbs while its whole footprint is inside an elevator zone.
    /// State `(x, y, z, θ, v)`, control `(a, δ)`; z rises by `climb_rate·dt` per step up to
    /// `top` and never decreases.
    ElevatorBicycle {
        /// Wheelbase L (m).
        wheelbase: Real,
        /// Acceleration clip (m/s²).
        max_accel: Real,
        /// Steering clip (rad).
        max_steer: Real,
        /// Speed clip (m/s).
        max_speed: Real,
        /// Climb speed inside a zone (m/s).
        climb_rate: Real,
        /// Height of the top floor (m).
        top: Real,
    },
    /// Longitudinal-only bicycle: heading fixed. State `(x, y, θ, v)`, control `(a)`.
    Longitudinal {
        /// Acceleration clip (m/s²).
        max_accel: Real,
        /// Speed clip (m/s).
        max_speed: Real,
    },
}

/// What a step needs besides state and control.
#[derive(Clone, Copy, Debug)]
pub struct StepContext<'a> {
    /// Integration step (s).
    pub dt: Real,
    /// Elevator zones of the world.
    pub zones: &'a [Zone],
    /// The robot's footprint (for the in-zone test).
    pub footprint: Footprint,
}

#[inline]
fn clip(v: Real, m: Real) -> Real {
    v.clamp(-m, m)
}

impl Dynamics {
    /// Short name of the model, as in world files.
    pub fn kind(&self) -> &'static str {
        match self {
            Dynamics::DoubleIntegrator { .. } => "DoubleIntegrator",
            Dynamics::Bicycle { .. } => "Bicycle",
            Dynamics::ElevatorBicycle { .. } => "ElevatorBicycle",
            Dynamics::Longitudinal { .. } => "Longitudinal",
        }
    }

    /// Number of meaningful state entries.
    pub fn state_dim(&self) -> usize {
        match self {
            Dynamics::ElevatorBicycle { .. } => 5,
            _ => 4,
        }
    }

    /// Number of meaningful control entries.
    pub fn control_dim(&self) -> usize {
        match self {
            Dynamics::Longitudinal { .. } => 1,
            _ => 2,
        }
    }

    /// Names of the state entries, for messages and reports.
    pub fn state_names(&self) -> &'static [&'static str] {
        match self {
            Dynamics::DoubleIntegrator { .. } => &["px", "py", "vx", "vy"],
            Dynamics::ElevatorBicycle { .. } => &["x", "y", "z", "theta", "v"],
            _ => &["x", "y", "theta", "v"],
        }
    }

    /// The model's numeric parameters with their names, for validation.
    pub fn parameters(&self) -> Vec<(&'static str, Real)> {
        match *self {
            Dynamics::DoubleIntegrator {
                max_accel,
                max_speed,
            } => {
                vec![("max_accel", max_accel), ("max_speed", max_speed)]
            }
            Dynamics::Bicycle {
                wheelbase,
                max_accel,
                max_steer,
                max_speed,
            } => vec![
                ("wheelbase", wheelbase),
                ("max_accel", max_accel),
                ("max_steer", max_steer),
                ("max_speed", max_speed),
            ],
            Dynamics::ElevatorBicycle {
                wheelbase,
                max_accel,
                max_steer,
                max_speed,
                climb_rate,
                top,
            } => vec![
                ("wheelbase", wheelbase),
                ("max_accel", max_accel),
                ("max_steer", max_steer),
                ("max_speed", max_speed),
                ("climb_rate", climb_rate),
                ("top", top),
            ],
            Dynamics::Longitudinal {
                max_accel,
                max_speed,
            } => {
                vec![("max_accel", max_accel), ("max_speed", max_speed)]
            }
        }
    }

    /// The pose of a state. `floor` is the height of a robot whose model has no z.
    #[inline]
    pub fn pose(&self, s: &State, floor: Real) -> Pose {
        match self {
            Dynamics::DoubleIntegrator { .. } => Pose {
                x: s[0],
                y: s[1],
                theta: 0.0,
                z: floor,
            },
            Dynamics::ElevatorBicycle { .. } => Pose {
                x: s[0],
                y: s[1],
                theta: s[3],
                z: s[2],
            },
            _ => Pose {
                x: s[0],
                y: s[1],
                theta: s[2],
                z: floor,
            },
        }
    }

    /// Squared speed of a state, from the stored (unclipped) velocity.
    #[inline]
    pub fn speed_sq(&self, s: &State) -> Real {
        match self {
            Dynamics::DoubleIntegrator { .. } => s[2] * s[2] + s[3] * s[3],
            Dynamics::ElevatorBicycle { .. } => s[4] * s[4],
            _ => s[3] * s[3],
        }
    }

    /// One step: returns `f(s, u)`.
    #[inline]
    pub fn step(&self, s: &State, u: &Control, ctx: &StepContext<'_>) -> State {
        let dt = ctx.dt;
        match *self {
            Dynamics::DoubleIntegrator {
                max_accel,
                max_speed,
            } => {
                let ax = clip(u[0], max_accel);
                let ay = clip(u[1], max_accel);
                let vx = clip(s[2], max_speed);
                let vy = clip(s[3], max_speed);
                [
                    s[0] + vx * dt + 0.5 * ax * dt * dt,
                    s[1] + vy * dt + 0.5 * ay * dt * dt,
                    vx + ax * dt,
                    vy + ay * dt,
                    0.0,
                ]
            }
            Dynamics::Bicycle {
                wheelbase,
                max_accel,
                max_steer,
                max_speed,
            } => {
                let (x, y, th, v) = bicycle(
                    s[0], s[1], s[2], s[3], u, wheelbase, max_accel, max_steer, max_speed, dt,
                );
                [x, y, th, v, 0.0]
            }
            Dynamics::ElevatorBicycle {
                wheelbase,
                max_accel,
                max_steer,
                max_speed,
                climb_rate,
                top,
            } => {
                let (x, y, th, v) = bicycle(
                    s[0], s[1], s[3], s[4], u, wheelbase, max_accel, max_steer, max_speed, dt,
                );
                let mut z = s[2];
                let pose = Pose { x, y, theta: th, z };
                let corners = ctx.footprint.corners(&pose);
                let inside = ctx
                    .zones
                    .iter()
                    .any(|zn| corners.iter().all(|&(cx, cy)| zn.contains(cx, cy)));
                if inside {
                    z = (z + climb_rate * dt).min(top);
                }
                [x, y, z, th, v]
            }
            Dynamics::Longitudinal {
                max_accel,
                max_speed,
            } => {
                let a = clip(u[0], max_accel);
                let v = clip(s[3], max_speed);
                let (sn, cs) = s[2].sin_cos();
                [
                    s[0] + v * cs * dt,
                    s[1] + v * sn * dt,
                    s[2],
                    v + a * dt,
                    0.0,
                ]
            }
        }
    }

    /// Roll out `controls` (row-major `T × control_dim`) from `start`, writing the `T`
    /// next states `x(1) … x(T)` into `out` (the initial state is not included).
    pub fn rollout(
        &self,
        start: &State,
        controls: &[Real],
        ctx: &StepContext<'_>,
        out: &mut Vec<State>,
    ) {
        let m = self.control_dim();
        out.clear();
        let mut s = *start;
        for u in controls.chunks_exact(m) {
            let mut c = [0.0; MAX_CONTROL];
            c[..m].copy_from_slice(u);
            s = self.step(&s, &c, ctx);
            out.push(s);
        }
    }
}

/// Forward-Euler kinematic bicycle on `(x, y, θ, v)` using the current heading.
#[allow(clippy::too_many_arguments)]
#[inline]
fn bicycle(
    x: Real,
    y: Real,
    th: Real,
    v: Real,
    u: &Control,
    wheelbase: Real,
    max_accel: Real,
    max_steer: Real,
    max_speed: Real,
    dt: Real,
) -> (Real, Real, Real, Real) {
    let a = clip(u[0], max_accel);
    let d = clip(u[1], max_steer);
    let v = clip(v, max_speed);
    let (sn, cs) = th.sin_cos();
    (
        x + v * cs * dt,
        y + v * sn * dt,
        th + v / wheelbase * d.tan() * dt,
        v + a * dt,
    )
}

#[cfg(test)]
#[allow(clippy::excessive_precision)]
mod tests {
    use super::*;

    fn ctx(dt: Real, zones: &[Zone], footprint: Footprint) -> StepContext<'_> {
        StepContext {
            dt,
            zones,
            footprint,
        }
    }

    fn test_control(t: usize, k: usize, d: usize) -> Real {
        1.5 * (0.05 * t as Real + 0.7 * k as Real + 1.3 * d as Real).sin()
    }

    #[test]
    fn double_integrator_rollout_matches_reference_states() {
        let dynm = Dynamics::DoubleIntegrator {
            max_accel: 1.0,
            max_speed: 5.0,
        };
        let u: Vec<Real> = (0..200)
            .flat_map(|t| (0..2).map(move |d| test_control(t, 0, d)))
            .collect();
        let mut out = Vec::new();
        let fp = Footprint::Circle { radius: 1.5 };
        dynm.rollout(
            &[17.5, 0.0, 0.0, 0.0, 0.0],
            &u,
            &ctx(0.1, &[], fp),
            &mut out,
        );
        let close = |a: &State, b: [Real; 4]| {
            a.iter()
                .zip(b)
                .all(|(x, y)| (x - y).abs() < 1e-3 * (1.0 + y.abs()))
        };
        assert!(close(&out[0], [17.5, 0.005, 0.0, 0.1]), "{:?}", out[0]);
        assert!(
            close(&out[100], [46.485634, 10.201867, 1.8201883, -1.8522767]),
            "{:?}",
            out[100]
        );
        assert!(
            close(&out[199], [68.809723, 20.71183, 4.4488344, 0.03254237]),
            "{:?}",
            out[199]
        );
    }

    #[test]
    fn bicycle_rollout_matches_reference_states() {
        let dynm = Dynamics::Bicycle {
            wheelbase: 3.0,
            max_accel: 1.0,
            max_steer: 0.25,
            max_speed: 5.0,
        };
        let u: Vec<Real> = (0..200)
            .flat_map(|t| (0..2).map(move |d| test_control(t, 0, d)))
            .collect();
        let mut out = Vec::new();
        let fp = Footprint::Rect {
            length: 5.0,
            width: 3.0,
            rear: 0.8,
            height: 0.0,
        };
        let pi = std::f32::consts::PI;
        dynm.rollout(
            &[25.0, 0.0, -pi, 0.0, 0.0],
            &u,
            &ctx(0.25, &[], fp),
            &mut out,
        );
        let want = [-6.1237535, -17.67291, -5.4602857, -2.6774342];
        assert!(
            out[100].iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-3),
            "{:?}",
            out[100]
        );
        let want = [-13.714312, 24.193071, -12.947031, 3.8929477];
        assert!(
            out[199].iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-3),
            "{:?}",
            out[199]
        );
    }

    #[test]
    fn longitudinal_stored_velocity_exceeds_clip() {
        let dynm = Dynamics::Longitudinal {
            max_accel: 1.0,
            max_speed: 5.0,
        };
        let u: Vec<Real> = (0..85).map(|t| test_control(t, 0, 0)).collect();
        let mut out = Vec::new();
        let fp = Footprint::Rect {
            length: 1.85,
            width: 1.25,
            rear: 0.5,
            height: 0.0,
        };
        dynm.rollout(
            &[3.0, 8.0, 0.0, 0.0, 0.0],
            &u,
            &ctx(0.25, &[], fp),
            &mut out,
        );
        assert!((out[42][0] - 34.82968).abs() < 1e-3 && (out[42][3] - 5.25).abs() < 1e-5);
        assert!((out[84][0] - 80.48326).abs() < 1e-3 && (out[84][3] - 1.3225658).abs() < 1e-4);
    }

    #[test]
    fn elevator_robot_climbs_only_when_whole_footprint_inside() {
        let dynm = Dynamics::ElevatorBicycle {
            wheelbase: 3.0,
            max_accel: 1.0,
            max_steer: 0.25,
            max_speed: 5.0,
            climb_rate: 1.0,
            top: 5.0,
        };
        let zones = [Zone {
            x_min: -20.0,
            x_max: -10.0,
            y_min: -20.0,
            y_max: -10.0,
        }];
        let u = vec![0.0; 60];
        let mut out = Vec::new();
        let fp45 = Footprint::Rect {
            length: 4.5,
            width: 2.0,
            rear: 0.8,
            height: 0.175,
        };
        dynm.rollout(
            &[-15.0, -15.0, 0.0, 0.0, 0.0],
            &u,
            &ctx(0.25, &zones, fp45),
            &mut out,
        );
        assert_eq!(out[0][2], 0.25);
        assert_eq!(out[2][2], 0.75);
        assert_eq!(out[18][2], 4.75);
        assert_eq!(out[19][2], 5.0);
        assert_eq!(out[29][2], 5.0);
        dynm.rollout(
            &[-10.95, -15.0, 0.0, 0.0, 0.0],
            &u,
            &ctx(0.25, &zones, fp45),
            &mut out,
        );
        assert_eq!(out[29][2], 5.0);
        let fp50 = Footprint::Rect {
            length: 5.0,
            width: 2.0,
            rear: 0.8,
            height: 0.175,
        };
        dynm.rollout(
            &[-10.95, -15.0, 0.0, 0.0, 0.0],
            &u,
            &ctx(0.25, &zones, fp50),
            &mut out,
        );
        assert_eq!(out[29][2], 0.0);
    }
}
