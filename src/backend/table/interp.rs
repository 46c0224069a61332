//! The Rust reference interpreter of the device tables: it reads a [`Tables`] word array
//! exactly as the WGSL kernels do, and the reference reverse step built on it.

use crate::math::{Real, SAME_FLOOR_EPS, relu};

use super::layout::*;
use super::random::normal;
use crate::backend::lanes::{box_dist_sq, sincos};

/// Lane-free rollout state (as in the lane kernel).
#[derive(Clone, Copy, Debug, Default)]
struct St {
    x: Real,
    y: Real,
    th: Real,
    v: Real,
    z: Real,
    vx: Real,
    vy: Real,
    s: Real,
    c: Real,
}

/// Reads a [`Tables`] word array exactly as the WGSL kernels do: the reference the GPU is
/// tested against, and itself tested against
/// [`LocalProblem::candidate_cost`](crate::problem::LocalProblem::candidate_cost).
pub struct Interpreter<'a> {
    w: &'a [u32],
}

/// One rolled-out step as the cost terms see it.
#[derive(Clone, Copy, Debug)]
struct View {
    t: u32,
    st: St,
    cx: Real,
    cy: Real,
}

impl<'a> Interpreter<'a> {
    /// An interpreter over `words` (a [`Tables::words`]).
    pub fn new(words: &'a [u32]) -> Self {
        Interpreter { w: words }
    }

    fn u(&self, i: usize) -> u32 {
        self.w[i]
    }

    fn f(&self, i: usize) -> Real {
        Real::from_bits(self.w[i])
    }

    fn rec(&self, k: usize) -> usize {
        self.u(header::ROBOTS) as usize + k * ROBOT_WORDS
    }

    fn horizon(&self) -> usize {
        self.u(header::HORIZON) as usize
    }

    fn init(&self, k: usize) -> St {
        let r = self.rec(k);
        let start = |i| self.f(r + robot::START + i);
        let mut st = St {
            x: start(0),
            y: start(1),
            z: self.f(r + robot::FLOOR),
            c: 1.0,
            ..St::default()
        };
        match self.u(r + robot::DYNAMICS) {
            dynamics_code::DOUBLE_INTEGRATOR => {
                st.vx = start(2);
                st.vy = start(3);
            }
            dynamics_code::ELEVATOR_BICYCLE => {
                st.z = start(2);
                st.th = start(3);
                st.v = start(4);
            }
            _ => {
                st.th = start(2);
                st.v = start(3);
            }
        }
        if self.u(r + robot::DYNAMICS) != dynamics_code::DOUBLE_INTEGRATOR {
            let (s, c) = sincos(st.th);
            st.s = s;
            st.c = c;
        }
        st
    }

    fn step(&self, k: usize, st: &mut St, u0: Real, u1: Real) {
        let r = self.rec(k);
        let dt = self.f(header::DT);
        let acc = self.f(r + robot::MAX_ACCEL);
        let speed = self.f(r + robot::MAX_SPEED);
        match self.u(r + robot::DYNAMICS) {
            dynamics_code::DOUBLE_INTEGRATOR => {
                let ax = u0.clamp(-acc, acc);
                let ay = u1.clamp(-acc, acc);
                let vx = st.vx.clamp(-speed, speed);
                let vy = st.vy.clamp(-speed, speed);
                st.x += vx * dt + 0.5 * ax * dt * dt;
                st.y += vy * dt + 0.5 * ay * dt * dt;
                st.vx = vx + ax * dt;
                st.vy = vy + ay * dt;
            }
            dynamics_code::LONGITUDINAL => {
                let a = u0.clamp(-acc, acc);
                let v = st.v.clamp(-speed, speed);
                st.x += v * st.c * dt;
                st.y += v * st.s * dt;
                st.v = v + a * dt;
            }
            code => {
                let steer = self.f(r + robot::MAX_STEER);
                let a = u0.clamp(-acc, acc);
                let delta = u1.clamp(-steer, steer);
                let v = st.v.clamp(-speed, speed);
                let (sd, cd) = sincos(delta);
                st.x += v * st.c * dt;
                st.y += v * st.s * dt;
                st.th += v / self.f(r + robot::WHEELBASE) * (sd / cd) * dt;
                st.v = v + a * dt;
                let (s, c) = sincos(st.th);
                st.s = s;
                st.c = c;
                if code == dynamics_code::ELEVATOR_BICYCLE {
                    self.climb(k, st, dt);
                }
            }
        }
    }

    fn climb(&self, k: usize, st: &mut St, dt: Real) {
        let r = self.rec(k);
        let nz = self.u(header::N_ZONES) as usize;
        let zo = self.u(header::ZONES) as usize;
        let (off, hl, hw) = (
            self.f(r + robot::OFF),
            self.f(r + robot::HL),
            self.f(r + robot::HW),
        );
        let (cx, cy) = (st.x + off * st.c, st.y + off * st.s);
        let (lx, ly) = (st.c * hl, st.s * hl);
        let (wx, wy) = (-st.s * hw, st.c * hw);
        let corners = [
            (cx - lx - wx, cy - ly - wy),
            (cx + lx - wx, cy + ly - wy),
            (cx + lx + wx, cy + ly + wy),
            (cx - lx + wx, cy - ly + wy),
        ];
        let mut inside = false;
        for i in 0..nz {
            let b = zo + i * MAP_WORDS;
            let (x0, x1, y0, y1) = (self.f(b), self.f(b + 1), self.f(b + 2), self.f(b + 3));
            inside |= corners
                .iter()
                .all(|&(px, py)| x0 <= px && px <= x1 && y0 <= py && py <= y1);
        }
        if inside {
            let rate = self.f(r + robot::CLIMB_RATE);
            let top = self.f(r + robot::TOP);
            st.z = (st.z + rate * dt).min(top);
        }
    }

    fn centre(&self, k: usize, st: &St) -> (Real, Real) {
        let r = self.rec(k);
        if self.u(r + robot::SHAPE) == 0 {
            (st.x, st.y)
        } else {
            let off = self.f(r + robot::OFF);
            (st.x + off * st.c, st.y + off * st.s)
        }
    }

    /// Broadcast records (`T × BCAST_FLOATS`) of robot `k`'s rollout of `controls`.
    pub fn rollout(&self, k: usize, controls: &[Real]) -> Vec<Real> {
        let m = self.u(self.rec(k) + robot::M) as usize;
        let mut st = self.init(k);
        let mut out = Vec::with_capacity(self.horizon() * BCAST_FLOATS);
        for t in 0..self.horizon() {
            let u0 = controls[t * m];
            let u1 = if m > 1 { controls[t * m + 1] } else { 0.0 };
            self.step(k, &mut st, u0, u1);
            let (cx, cy) = self.centre(k, &st);
            out.extend_from_slice(&[cx, cy, st.c, st.s, st.x, st.y, st.th, st.z]);
        }
        out
    }

    /// Cost of robot `k`'s candidate `controls` (`T × m`) against the broadcast records
    /// `bcast` (`N × T × BCAST_FLOATS`), and the robot–robot pair checks that survived
    /// culling.
    pub fn candidate_cost(&self, k: usize, controls: &[Real], bcast: &[Real]) -> (Real, u32) {
        let r = self.rec(k);
        let m = self.u(r + robot::M) as usize;
        let first = self.u(r + robot::TERM_FIRST) as usize;
        let count = self.u(r + robot::TERM_COUNT) as usize;
        let terms = self.u(header::TERMS) as usize;
        let mut st = self.init(k);
        let mut total: Real = 0.0;
        let mut effort: Real = 0.0;
        let mut checks = 0u32;
        for t in 0..self.horizon() {
            let u0 = controls[t * m];
            effort += u0 * u0;
            let u1 = if m > 1 {
                let u1 = controls[t * m + 1];
                effort += u1 * u1;
                u1
            } else {
                0.0
            };
            self.step(k, &mut st, u0, u1);
            let (cx, cy) = self.centre(k, &st);
            let view = View {
                t: t as u32 + 1,
                st,
                cx,
                cy,
            };
            for i in first..first + count {
                let row = terms + i * TERM_WORDS;
                total += self.term_step(k, row, &view, bcast, &mut checks);
            }
        }
        for i in first..first + count {
            let row = terms + i * TERM_WORDS;
            if self.u(row + term::KIND) == TermCode::ControlEffort as u32 {
                total += self.f(row + term::P0) * effort.sqrt();
            }
        }
        (total, checks)
    }

    fn term_step(&self, k: usize, row: usize, v: &View, bcast: &[Real], checks: &mut u32) -> Real {
        let r = self.rec(k);
        let p = |i: usize| self.f(row + term::P0 + i);
        let in_window = v.t >= self.u(row + term::FROM);
        let goal = |i: usize| self.f(r + robot::GOAL + i);
        let st = &v.st;
        let Some(code) = TermCode::from_word(self.u(row + term::KIND)) else {
            return 0.0;
        };
        match code {
            TermCode::GoalSquared => {
                if !in_window {
                    return 0.0;
                }
                let e0 = st.x - goal(0);
                let e1 = st.y - goal(1);
                let e2 = st.z - goal(2);
                p(0) * (p(1) * e0 * e0 + p(2) * e1 * e1 + p(3) * e2 * e2)
            }
            TermCode::GoalDistance => {
                if !in_window {
                    return 0.0;
                }
                let e0 = p(1) * (st.x - goal(0));
                let e1 = p(2) * (st.y - goal(1));
                let e2 = p(3) * (st.z - goal(2));
                p(0) * (e0 * e0 + e1 * e1 + e2 * e2).sqrt()
            }
            TermCode::Speed => {
                if !in_window {
                    return 0.0;
                }
                if self.u(r + robot::DYNAMICS) == dynamics_code::DOUBLE_INTEGRATOR {
                    p(0) * (st.vx * st.vx + st.vy * st.vy)
                } else {
                    p(0) * (st.v * st.v)
                }
            }
            TermCode::ControlEffort => 0.0,
            TermCode::RobotCollision => self.robots_step(k, p(0), v, bcast, checks),
            TermCode::ObstacleClearance => p(0) * self.obstacles_step(k, v),
            TermCode::Boundary => {
                let flags = self.u(row + term::P0 + 1);
                let mut n = 0u32;
                n += (flags & 1 != 0 && st.x <= p(2)) as u32;
                n += (flags & 2 != 0 && st.x >= p(3)) as u32;
                n += (flags & 4 != 0 && st.y <= p(4)) as u32;
                n += (flags & 8 != 0 && st.y >= p(5)) as u32;
                p(0) * n as Real
            }
        }
    }

    fn robots_step(
        &self,
        k: usize,
        buffer: Real,
        v: &View,
        bcast: &[Real],
        checks: &mut u32,
    ) -> Real {
        let r = self.rec(k);
        let n = self.u(header::N_ROBOTS) as usize;
        let horizon = self.horizon();
        let pw = self.u(header::PAIR_W) as usize + k * n;
        let ro = self.u(header::ROSTER) as usize;
        let own_circle = self.u(r + robot::SHAPE) == 0;
        let (radius, hl, hw, bound) = (
            self.f(r + robot::RADIUS),
            self.f(r + robot::HL),
            self.f(r + robot::HW),
            self.f(r + robot::BOUND),
        );
        let st = &v.st;
        let t = v.t as usize - 1;
        let mut sum: Real = 0.0;
        for j in 0..n {
            let w = self.f(pw + j);
            if w == 0.0 {
                continue;
            }
            let b = &bcast[(j * horizon + t) * BCAST_FLOATS..][..BCAST_FLOATS];
            let q = ro + j * ROSTER_WORDS;
            let dx = b[0] - v.cx;
            let dy = b[1] - v.cy;
            let reach = bound + self.f(q + roster::BOUND) + buffer;
            if dx * dx + dy * dy > reach * reach || (b[7] - st.z).abs() >= SAME_FLOOR_EPS {
                continue;
            }
            *checks += 1;
            let other_circle = self.u(q + roster::SHAPE) == 0;
            let pen = match (own_circle, other_circle) {
                (true, true) => {
                    let rr = radius + self.f(q + roster::RADIUS) + buffer;
                    let dx = st.x - b[4];
                    let dy = st.y - b[5];
                    relu(rr * rr - (dx * dx + dy * dy))
                }
                (false, false) => sat(
                    v.cx,
                    v.cy,
                    st.c,
                    st.s,
                    hl,
                    hw,
                    b[0],
                    b[1],
                    b[2],
                    b[3],
                    self.f(q + roster::HL),
                    self.f(q + roster::HW),
                ),
                (false, true) => {
                    // own box, other disc
                    let rr = self.f(q + roster::RADIUS) + buffer;
                    relu(rr * rr - box_dist_sq(v.cx, v.cy, st.c, st.s, hl, hw, b[4], b[5]))
                }
                (true, false) => {
                    // own disc, other box
                    let rr = radius + buffer;
                    let (qhl, qhw) = (self.f(q + roster::HL), self.f(q + roster::HW));
                    relu(rr * rr - box_dist_sq(b[0], b[1], b[2], b[3], qhl, qhw, st.x, st.y))
                }
            };
            sum += w * pen;
        }
        sum
    }

    fn obstacles_step(&self, k: usize, v: &View) -> Real {
        let r = self.rec(k);
        let no = self.u(header::N_OBSTACLES) as usize;
        let oo = self.u(header::OBSTACLES) as usize;
        let circle = self.u(r + robot::SHAPE) == 0;
        let (radius, hl, hw, h, bound) = (
            self.f(r + robot::RADIUS),
            self.f(r + robot::HL),
            self.f(r + robot::HW),
            self.f(r + robot::HEIGHT),
            self.f(r + robot::BOUND),
        );
        let st = &v.st;
        let mut sum: Real = 0.0;
        for i in 0..no {
            let b = oo + i * MAP_WORDS;
            let (ox, oy, oz, or) = (self.f(b), self.f(b + 1), self.f(b + 2), self.f(b + 3));
            let dx = ox - v.cx;
            let dy = oy - v.cy;
            let reach = bound + or;
            if dx * dx + dy * dy >= reach * reach {
                continue;
            }
            let r2 = or * or;
            let (dxy2, z, hh) = if circle {
                let d = relu((dx * dx + dy * dy).sqrt() - radius);
                (d * d, st.z, 0.0)
            } else {
                (box_dist_sq(v.cx, v.cy, st.c, st.s, hl, hw, ox, oy), st.z, h)
            };
            let qz = oz - z;
            let ez = relu(-qz).max(relu(qz - hh));
            sum += relu(r2 - (dxy2 + ez * ez));
        }
        sum
    }
}

/// SAT on the four axes of two boxes as 1.0 / 0.0 (touching overlaps), written as
/// [`crate::geometry::collide_rect_rect`].
#[allow(clippy::too_many_arguments)]
fn sat(
    acx: Real,
    acy: Real,
    aux: Real,
    auy: Real,
    ahl: Real,
    ahw: Real,
    bcx: Real,
    bcy: Real,
    bux: Real,
    buy: Real,
    bhl: Real,
    bhw: Real,
) -> Real {
    let dx = acx - bcx;
    let dy = acy - bcy;
    let axes = [(aux, auy), (-auy, aux), (bux, buy), (-buy, bux)];
    for (axx, axy) in axes {
        let ra = ahl * (aux * axx + auy * axy).abs() + ahw * (-auy * axx + aux * axy).abs();
        let rb = bhl * (bux * axx + buy * axy).abs() + bhw * (-buy * axx + bux * axy).abs();
        if (dx * axx + dy * axy).abs() > ra + rb {
            return 0.0;
        }
    }
    1.0
}

/// What one reverse step computes for one robot, on the CPU, the way the GPU does it:
/// candidates from [`normal`], costs by [`Interpreter::candidate_cost`] (or given), the
/// softmax, the weighted mean and the update. The reference of the GPU step.
pub struct ReferenceStep {
    /// Candidate costs.
    pub costs: Vec<Real>,
    /// Softmax weights.
    pub weights: Vec<Real>,
    /// The updated controls.
    pub controls: Vec<Real>,
}

/// One reverse step of robot `k` on the CPU, as the GPU computes it. `costs`, when given,
/// replaces the interpreter's costs (to test the reduction on the GPU's own costs).
pub fn reference_step(
    tables: &Tables,
    k: usize,
    controls: &[Real],
    bcast: &[Real],
    seed: u64,
    p: &crate::diffusion::StepParams,
    costs: Option<&[Real]>,
) -> ReferenceStep {
    let it = Interpreter::new(&tables.words);
    let s_count = tables.samples[k];
    let len = controls.len();
    let center = 1.0 / p.alpha_bar.sqrt();
    let cand = |s: usize, e: usize| p.sigma * normal(seed, k, p.step, s, e) + controls[e] * center;
    let costs: Vec<Real> = match costs {
        Some(c) => c[..s_count].to_vec(),
        None => (0..s_count)
            .map(|s| {
                let u: Vec<Real> = (0..len).map(|e| cand(s, e)).collect();
                it.candidate_cost(k, &u, bcast).0
            })
            .collect(),
    };
    let temperature = Real::from_bits(tables.words[it.rec(k) + robot::TEMPERATURE]);
    let mut weights = vec![0.0; s_count];
    crate::diffusion::softmax_weights(&costs, temperature, &mut weights);
    let mut mean = vec![0.0; len];
    for (s, &w) in weights.iter().enumerate() {
        if w == 0.0 {
            continue;
        }
        for (e, m) in mean.iter_mut().enumerate() {
            *m += w * cand(s, e);
        }
    }
    let mut y = controls.to_vec();
    crate::diffusion::update(&mut y, &mean, p);
    ReferenceStep {
        costs,
        weights,
        controls: y,
    }
}
