// DMBD on the device: one reverse step for every robot of a team at once.
//
// The layout constants (H_*, R_*, T_*, Q_*, TERM_*, DYN_*) are prepended by
// dmbd::backend::table::wgsl_prelude(), so this file and the Rust reference interpreter
// (src/backend/table.rs, `Interpreter`) read the same word table the same way. Keep the
// two in step: tests/gpu.rs compares them term by term.
//
// Entry points, dispatched in this order every step:
//   sample_cost   one thread per (sample, robot): draw the candidate from the counter RNG,
//                 roll it out through the robot's own dynamics, interpret the robot's own
//                 term rows against the broadcast; write its cost.
//   softmax       one workgroup per robot: stable softmax of −cost/λ (max subtracted),
//                 best cost and effective sample size into the step's stats slot.
//   mean_update   one workgroup per (4 control elements, robot): the weighted mean of the
//                 regenerated candidates and the DMBD update of Y_k in place.
//   broadcast     one thread per robot: roll out the new Y_k into the next broadcast.
//
// Information hiding: the threads of robot k read robot k's record, term rows and
// pair-weight row, the public map (obstacles, zones), the public roster (footprints) and
// the broadcast; nothing else of another robot.

struct StepParams {
    sigma: f32,
    center: f32,            // 1/sqrt(alpha_bar_i): candidates are centred on Y_k * center
    sqrt_alpha_bar: f32,
    sqrt_alpha: f32,
    one_minus_alpha_bar: f32,
    step: u32,              // sequence number of the reverse step (RNG counter)
    slot: u32,              // stats slot of this step
    explicit_mode: u32,     // 1: candidates come from `cands` (parity tests)
    key0: u32,
    key1: u32,
    pad0: u32,
    pad1: u32,
}

@group(0) @binding(0) var<storage, read> tab: array<u32>;
@group(0) @binding(1) var<storage, read_write> ctrl: array<f32>;
@group(0) @binding(2) var<storage, read_write> bcast: array<f32>;
@group(0) @binding(3) var<storage, read_write> costs: array<f32>;
@group(0) @binding(4) var<storage, read_write> weights: array<f32>;
@group(0) @binding(5) var<storage, read_write> stats: array<f32>;
@group(0) @binding(6) var<storage, read_write> pair_counts: array<atomic<u32>>;
@group(0) @binding(7) var<storage, read> cands: array<f32>;
@group(1) @binding(0) var<uniform> sp: StepParams;

fn tf(i: u32) -> f32 {
    return bitcast<f32>(tab[i]);
}

fn relu(x: f32) -> f32 {
    return max(x, 0.0);
}

fn is_finite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) != 0x7f800000u;
}

// ---- sine and cosine: the CPU lane kernel's polynomials (src/backend/lanes.rs) ----------

fn sincos(x: f32) -> vec2<f32> {
    let k = round(x * 0.63661975);
    let r = ((x - k * 1.5703125) - k * 4.837513e-4) - k * 7.5497894e-8;
    let r2 = r * r;
    let s = r + r * r2 * (-1.6666655e-1 + r2 * (8.332161e-3 + r2 * -1.9515296e-4));
    let c = 1.0 - 0.5 * r2 + r2 * r2 * (4.1666646e-2 + r2 * (-1.3887316e-3 + r2 * 2.4433157e-5));
    let q = i32(k) & 3;
    var s1 = s;
    var c1 = c;
    if ((q & 1) == 1) {
        s1 = c;
        c1 = -s;
    }
    if ((q & 2) == 2) {
        s1 = -s1;
        c1 = -c1;
    }
    return vec2<f32>(s1, c1);
}

// ---- counter-based normals: Philox 4x32-10 and Box-Muller (table.rs: normals4) ----------

fn mulhilo(a: u32, b: u32) -> vec2<u32> {
    let al = a & 0xffffu;
    let ah = a >> 16u;
    let bl = b & 0xffffu;
    let bh = b >> 16u;
    let ll = al * bl;
    let lh = al * bh;
    let hl = ah * bl;
    let hh = ah * bh;
    let mid = (ll >> 16u) + (lh & 0xffffu) + (hl & 0xffffu);
    let hi = hh + (lh >> 16u) + (hl >> 16u) + (mid >> 16u);
    return vec2<u32>(hi, a * b);
}

fn philox(counter: vec4<u32>, key: vec2<u32>) -> vec4<u32> {
    var c = counter;
    var k = key;
    for (var i = 0u; i < 10u; i++) {
        let p0 = mulhilo(0xD2511F53u, c.x);
        let p1 = mulhilo(0xCD9E8D57u, c.z);
        c = vec4<u32>(p1.x ^ c.y ^ k.x, p1.y, p0.x ^ c.w ^ k.y, p0.y);
        k = k + vec2<u32>(0x9E3779B9u, 0xBB67AE85u);
    }
    return c;
}

fn box_muller(a: u32, b: u32) -> vec2<f32> {
    let u1 = f32((a >> 8u) + 1u) * (1.0 / 16777216.0);
    let u2 = f32(b >> 8u) * (1.0 / 16777216.0);
    let rad = sqrt(-2.0 * log(u1));
    let sc = sincos(6.2831855 * u2);
    return vec2<f32>(rad * sc.y, rad * sc.x);
}

// normals of elements 4q..4q+3 of candidate `s` of robot `k` at this step
fn normals4(k: u32, s: u32, q: u32) -> vec4<f32> {
    let r = philox(vec4<u32>(s, q, sp.step, k), vec2<u32>(sp.key0, sp.key1));
    return vec4<f32>(box_muller(r.x, r.y), box_muller(r.z, r.w));
}

// ---- a robot's record, state and dynamics ------------------------------------------------

struct Robot {
    index: u32,
    dyn_code: u32,
    m: u32,
    samples: u32,
    ctrl_off: u32,
    term_first: u32,
    term_count: u32,
    shape: u32,
    wheelbase: f32,
    max_accel: f32,
    max_steer: f32,
    max_speed: f32,
    climb_rate: f32,
    top: f32,
    temperature: f32,
    radius: f32,
    off: f32,
    hl: f32,
    hw: f32,
    height: f32,
    bound: f32,
    goal: vec3<f32>,
}

fn load_robot(k: u32) -> Robot {
    let r = tab[H_ROBOTS] + k * ROBOT_WORDS;
    var rb: Robot;
    rb.index = k;
    rb.dyn_code = tab[r + R_DYNAMICS];
    rb.m = tab[r + R_M];
    rb.samples = tab[r + R_SAMPLES];
    rb.ctrl_off = tab[r + R_CTRL_OFF];
    rb.term_first = tab[r + R_TERM_FIRST];
    rb.term_count = tab[r + R_TERM_COUNT];
    rb.shape = tab[r + R_SHAPE];
    rb.wheelbase = tf(r + R_WHEELBASE);
    rb.max_accel = tf(r + R_MAX_ACCEL);
    rb.max_steer = tf(r + R_MAX_STEER);
    rb.max_speed = tf(r + R_MAX_SPEED);
    rb.climb_rate = tf(r + R_CLIMB_RATE);
    rb.top = tf(r + R_TOP);
    rb.temperature = tf(r + R_TEMPERATURE);
    rb.radius = tf(r + R_RADIUS);
    rb.off = tf(r + R_OFF);
    rb.hl = tf(r + R_HL);
    rb.hw = tf(r + R_HW);
    rb.height = tf(r + R_HEIGHT);
    rb.bound = tf(r + R_BOUND);
    rb.goal = vec3<f32>(tf(r + R_GOAL), tf(r + R_GOAL + 1u), tf(r + R_GOAL + 2u));
    return rb;
}

struct St {
    x: f32,
    y: f32,
    th: f32,
    v: f32,
    z: f32,
    vx: f32,
    vy: f32,
    s: f32,
    c: f32,
}

fn init_state(k: u32, rb: Robot) -> St {
    let r = tab[H_ROBOTS] + k * ROBOT_WORDS + R_START;
    var st: St;
    st.x = tf(r);
    st.y = tf(r + 1u);
    st.th = 0.0;
    st.v = 0.0;
    st.z = tf(tab[H_ROBOTS] + k * ROBOT_WORDS + R_FLOOR);
    st.vx = 0.0;
    st.vy = 0.0;
    st.s = 0.0;
    st.c = 1.0;
    if (rb.dyn_code == DYN_DOUBLE_INTEGRATOR) {
        st.vx = tf(r + 2u);
        st.vy = tf(r + 3u);
    } else if (rb.dyn_code == DYN_ELEVATOR_BICYCLE) {
        st.z = tf(r + 2u);
        st.th = tf(r + 3u);
        st.v = tf(r + 4u);
    } else {
        st.th = tf(r + 2u);
        st.v = tf(r + 3u);
    }
    if (rb.dyn_code != DYN_DOUBLE_INTEGRATOR) {
        let sc = sincos(st.th);
        st.s = sc.x;
        st.c = sc.y;
    }
    return st;
}

fn climb(rb: Robot, st: St, dt: f32) -> f32 {
    let cx = st.x + rb.off * st.c;
    let cy = st.y + rb.off * st.s;
    let lx = st.c * rb.hl;
    let ly = st.s * rb.hl;
    let wx = -st.s * rb.hw;
    let wy = st.c * rb.hw;
    let px = vec4<f32>(cx - lx - wx, cx + lx - wx, cx + lx + wx, cx - lx + wx);
    let py = vec4<f32>(cy - ly - wy, cy + ly - wy, cy + ly + wy, cy - ly + wy);
    let nz = tab[H_N_ZONES];
    let zo = tab[H_ZONES];
    var inside = false;
    for (var i = 0u; i < nz; i++) {
        let b = zo + i * MAP_WORDS;
        let x0 = tf(b);
        let x1 = tf(b + 1u);
        let y0 = tf(b + 2u);
        let y1 = tf(b + 3u);
        let ok = (vec4<f32>(x0) <= px) & (px <= vec4<f32>(x1)) & (vec4<f32>(y0) <= py) & (py <= vec4<f32>(y1));
        inside = inside || all(ok);
    }
    if (inside) {
        return min(st.z + rb.climb_rate * dt, rb.top);
    }
    return st.z;
}

fn dyn_step(rb: Robot, st0: St, u0: f32, u1: f32, dt: f32) -> St {
    var st = st0;
    if (rb.dyn_code == DYN_DOUBLE_INTEGRATOR) {
        let ax = clamp(u0, -rb.max_accel, rb.max_accel);
        let ay = clamp(u1, -rb.max_accel, rb.max_accel);
        let vx = clamp(st.vx, -rb.max_speed, rb.max_speed);
        let vy = clamp(st.vy, -rb.max_speed, rb.max_speed);
        st.x = st.x + (vx * dt + 0.5 * ax * dt * dt);
        st.y = st.y + (vy * dt + 0.5 * ay * dt * dt);
        st.vx = vx + ax * dt;
        st.vy = vy + ay * dt;
    } else if (rb.dyn_code == DYN_LONGITUDINAL) {
        let a = clamp(u0, -rb.max_accel, rb.max_accel);
        let v = clamp(st.v, -rb.max_speed, rb.max_speed);
        st.x = st.x + v * st.c * dt;
        st.y = st.y + v * st.s * dt;
        st.v = v + a * dt;
    } else {
        let a = clamp(u0, -rb.max_accel, rb.max_accel);
        let delta = clamp(u1, -rb.max_steer, rb.max_steer);
        let v = clamp(st.v, -rb.max_speed, rb.max_speed);
        let sd = sincos(delta);
        st.x = st.x + v * st.c * dt;
        st.y = st.y + v * st.s * dt;
        st.th = st.th + v / rb.wheelbase * (sd.x / sd.y) * dt;
        st.v = v + a * dt;
        let sc = sincos(st.th);
        st.s = sc.x;
        st.c = sc.y;
        if (rb.dyn_code == DYN_ELEVATOR_BICYCLE) {
            st.z = climb(rb, st, dt);
        }
    }
    return st;
}

fn centre(rb: Robot, st: St) -> vec2<f32> {
    if (rb.shape == 0u) {
        return vec2<f32>(st.x, st.y);
    }
    return vec2<f32>(st.x + rb.off * st.c, st.y + rb.off * st.s);
}

// ---- collision primitives (table.rs: box_dist_sq, sat) -----------------------------------

fn box_dist_sq(c: vec2<f32>, u: vec2<f32>, hl: f32, hw: f32, p: vec2<f32>) -> f32 {
    let dx = p.x - c.x;
    let dy = p.y - c.y;
    let ql = dx * u.x + dy * u.y;
    let qw = -dx * u.y + dy * u.x;
    let el = relu(abs(ql) - hl);
    let ew = relu(abs(qw) - hw);
    return el * el + ew * ew;
}

fn sat_axis(d: vec2<f32>, ax: vec2<f32>, au: vec2<f32>, ahl: f32, ahw: f32, bu: vec2<f32>, bhl: f32, bhw: f32) -> bool {
    let ra = ahl * abs(au.x * ax.x + au.y * ax.y) + ahw * abs(-au.y * ax.x + au.x * ax.y);
    let rb = bhl * abs(bu.x * ax.x + bu.y * ax.y) + bhw * abs(-bu.y * ax.x + bu.x * ax.y);
    return abs(d.x * ax.x + d.y * ax.y) > ra + rb;
}

fn sat(ac: vec2<f32>, au: vec2<f32>, ahl: f32, ahw: f32, bc: vec2<f32>, bu: vec2<f32>, bhl: f32, bhw: f32) -> f32 {
    let d = ac - bc;
    if (sat_axis(d, au, au, ahl, ahw, bu, bhl, bhw)) { return 0.0; }
    if (sat_axis(d, vec2<f32>(-au.y, au.x), au, ahl, ahw, bu, bhl, bhw)) { return 0.0; }
    if (sat_axis(d, bu, au, ahl, ahw, bu, bhl, bhw)) { return 0.0; }
    if (sat_axis(d, vec2<f32>(-bu.y, bu.x), au, ahl, ahw, bu, bhl, bhw)) { return 0.0; }
    return 1.0;
}

struct Pairs {
    sum: f32,
    checks: u32,
}

fn robots_step(rb: Robot, buffer: f32, t: u32, st: St, c: vec2<f32>) -> Pairs {
    let n = tab[H_N_ROBOTS];
    let horizon = tab[H_HORIZON];
    let pw = tab[H_PAIR_W] + rb.index * n;
    let ro = tab[H_ROSTER];
    var out: Pairs;
    out.sum = 0.0;
    out.checks = 0u;
    let own_u = vec2<f32>(st.c, st.s);
    for (var j = 0u; j < n; j++) {
        let w = tf(pw + j);
        if (w == 0.0) {
            continue;
        }
        let b = (j * horizon + t) * BCAST_FLOATS;
        let q = ro + j * ROSTER_WORDS;
        let bc = vec2<f32>(bcast[b], bcast[b + 1u]);
        let dx = bc.x - c.x;
        let dy = bc.y - c.y;
        let reach = rb.bound + tf(q + Q_BOUND) + buffer;
        if (dx * dx + dy * dy > reach * reach || abs(bcast[b + 7u] - st.z) >= SAME_FLOOR_EPS) {
            continue;
        }
        out.checks += 1u;
        let bu = vec2<f32>(bcast[b + 2u], bcast[b + 3u]);
        let bp = vec2<f32>(bcast[b + 4u], bcast[b + 5u]);
        let other_circle = tab[q + Q_SHAPE] == 0u;
        var pen = 0.0;
        if (rb.shape == 0u && other_circle) {
            let rr = rb.radius + tf(q + Q_RADIUS) + buffer;
            let ex = st.x - bp.x;
            let ey = st.y - bp.y;
            pen = relu(rr * rr - (ex * ex + ey * ey));
        } else if (rb.shape != 0u && !other_circle) {
            pen = sat(c, own_u, rb.hl, rb.hw, bc, bu, tf(q + Q_HL), tf(q + Q_HW));
        } else if (rb.shape != 0u) {
            let rr = tf(q + Q_RADIUS) + buffer;
            pen = relu(rr * rr - box_dist_sq(c, own_u, rb.hl, rb.hw, bp));
        } else {
            let rr = rb.radius + buffer;
            pen = relu(rr * rr - box_dist_sq(bc, bu, tf(q + Q_HL), tf(q + Q_HW), vec2<f32>(st.x, st.y)));
        }
        out.sum += w * pen;
    }
    return out;
}

fn obstacles_step(rb: Robot, st: St, c: vec2<f32>) -> f32 {
    let no = tab[H_N_OBSTACLES];
    let oo = tab[H_OBSTACLES];
    var sum = 0.0;
    for (var i = 0u; i < no; i++) {
        let b = oo + i * MAP_WORDS;
        let o = vec4<f32>(tf(b), tf(b + 1u), tf(b + 2u), tf(b + 3u));
        let dx = o.x - c.x;
        let dy = o.y - c.y;
        let reach = rb.bound + o.w;
        if (dx * dx + dy * dy >= reach * reach) {
            continue;
        }
        let r2 = o.w * o.w;
        var dxy2 = 0.0;
        // a disc robot is a flat cylinder (height 0) at its floor's height
        let z = st.z;
        var hh = 0.0;
        if (rb.shape == 0u) {
            let d = relu(sqrt(dx * dx + dy * dy) - rb.radius);
            dxy2 = d * d;
        } else {
            dxy2 = box_dist_sq(c, vec2<f32>(st.c, st.s), rb.hl, rb.hw, o.xy);
            hh = rb.height;
        }
        let qz = o.z - z;
        let ez = max(relu(-qz), relu(qz - hh));
        sum += relu(r2 - (dxy2 + ez * ez));
    }
    return sum;
}

// ---- the term interpreter (table.rs: Interpreter::term_step) -----------------------------

struct Cost {
    total: f32,
    checks: u32,
}

fn candidate_cost(k: u32, s: u32) -> Cost {
    let rb = load_robot(k);
    let horizon = tab[H_HORIZON];
    let dt = tf(H_DT);
    let terms = tab[H_TERMS];
    let len_max = tab[H_LEN_MAX];
    let s_max = tab[H_S_MAX];
    var st = init_state(k, rb);
    var total = 0.0;
    var effort = 0.0;
    var checks = 0u;
    var nrm = vec4<f32>(0.0);
    let explicit_base = (k * s_max + s) * len_max;
    for (var t = 0u; t < horizon; t++) {
        let e0 = t * rb.m;
        var u0 = 0.0;
        var u1 = 0.0;
        if (sp.explicit_mode != 0u) {
            u0 = cands[explicit_base + e0];
            if (rb.m > 1u) {
                u1 = cands[explicit_base + e0 + 1u];
            }
        } else {
            if ((e0 & 3u) == 0u) {
                nrm = normals4(k, s, e0 >> 2u);
            }
            u0 = sp.sigma * nrm[e0 & 3u] + ctrl[rb.ctrl_off + e0] * sp.center;
            if (rb.m > 1u) {
                u1 = sp.sigma * nrm[(e0 + 1u) & 3u] + ctrl[rb.ctrl_off + e0 + 1u] * sp.center;
            }
        }
        effort += u0 * u0;
        if (rb.m > 1u) {
            effort += u1 * u1;
        }
        st = dyn_step(rb, st, u0, u1, dt);
        let c = centre(rb, st);
        let t1 = t + 1u;
        for (var i = rb.term_first; i < rb.term_first + rb.term_count; i++) {
            let row = terms + i * TERM_WORDS;
            let in_window = t1 >= tab[row + T_FROM];
            let p0 = tf(row + T_P0);
            switch tab[row + T_KIND] {
                case TERM_GOAL_SQUARED: {
                    if (in_window) {
                        let e = vec3<f32>(st.x, st.y, st.z) - rb.goal;
                        total += p0 * (tf(row + T_P0 + 1u) * e.x * e.x + tf(row + T_P0 + 2u) * e.y * e.y + tf(row + T_P0 + 3u) * e.z * e.z);
                    }
                }
                case TERM_GOAL_DISTANCE: {
                    if (in_window) {
                        let e = vec3<f32>(tf(row + T_P0 + 1u), tf(row + T_P0 + 2u), tf(row + T_P0 + 3u)) * (vec3<f32>(st.x, st.y, st.z) - rb.goal);
                        total += p0 * sqrt(e.x * e.x + e.y * e.y + e.z * e.z);
                    }
                }
                case TERM_SPEED: {
                    if (in_window) {
                        if (rb.dyn_code == DYN_DOUBLE_INTEGRATOR) {
                            total += p0 * (st.vx * st.vx + st.vy * st.vy);
                        } else {
                            total += p0 * (st.v * st.v);
                        }
                    }
                }
                case TERM_ROBOT_COLLISION: {
                    let pr = robots_step(rb, p0, t, st, c);
                    total += pr.sum;
                    checks += pr.checks;
                }
                case TERM_OBSTACLE_CLEARANCE: {
                    total += p0 * obstacles_step(rb, st, c);
                }
                case TERM_BOUNDARY: {
                    let flags = tab[row + T_P0 + 1u];
                    var nv = 0u;
                    if ((flags & 1u) != 0u && st.x <= tf(row + T_P0 + 2u)) { nv += 1u; }
                    if ((flags & 2u) != 0u && st.x >= tf(row + T_P0 + 3u)) { nv += 1u; }
                    if ((flags & 4u) != 0u && st.y <= tf(row + T_P0 + 4u)) { nv += 1u; }
                    if ((flags & 8u) != 0u && st.y >= tf(row + T_P0 + 5u)) { nv += 1u; }
                    total += p0 * f32(nv);
                }
                default: {}
            }
        }
    }
    for (var i = rb.term_first; i < rb.term_first + rb.term_count; i++) {
        let row = terms + i * TERM_WORDS;
        if (tab[row + T_KIND] == TERM_CONTROL_EFFORT) {
            total += tf(row + T_P0) * sqrt(effort);
        }
    }
    var out: Cost;
    out.total = total;
    out.checks = checks;
    return out;
}

@compute @workgroup_size(64)
fn sample_cost(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.y;
    let s = gid.x;
    let n = tab[H_N_ROBOTS];
    if (k >= n) {
        return;
    }
    let samples = tab[tab[H_ROBOTS] + k * ROBOT_WORDS + R_SAMPLES];
    if (s >= samples) {
        return;
    }
    let c = candidate_cost(k, s);
    costs[k * tab[H_S_MAX] + s] = c.total;
    if (c.checks > 0u) {
        atomicAdd(&pair_counts[sp.slot * n + k], c.checks);
    }
}

// ---- softmax weights, one workgroup per robot (diffusion::softmax_weights) --------------

const WG_SOFTMAX: u32 = 256u;
var<workgroup> red: array<f32, 256>;

@compute @workgroup_size(256)
fn softmax(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) li: u32) {
    let k = wid.x;
    let n = tab[H_N_ROBOTS];
    let r = tab[H_ROBOTS] + k * ROBOT_WORDS;
    let samples = tab[r + R_SAMPLES];
    let temperature = tf(r + R_TEMPERATURE);
    let base = k * tab[H_S_MAX];
    // 1. best (lowest finite) cost
    var best = 3.4028235e38;
    for (var s = li; s < samples; s += WG_SOFTMAX) {
        let c = costs[base + s];
        if (is_finite(c)) {
            best = min(best, c);
        }
    }
    red[li] = best;
    workgroupBarrier();
    for (var w = WG_SOFTMAX / 2u; w > 0u; w >>= 1u) {
        if (li < w) {
            red[li] = min(red[li], red[li + w]);
        }
        workgroupBarrier();
    }
    best = red[0];
    workgroupBarrier();
    // 2. unnormalised weights exp(−(c − best)/λ) and their sum
    var sum = 0.0;
    for (var s = li; s < samples; s += WG_SOFTMAX) {
        let c = costs[base + s];
        var e = 0.0;
        if (is_finite(c)) {
            e = exp(-(c - best) / temperature);
        }
        weights[base + s] = e;
        sum += e;
    }
    red[li] = sum;
    workgroupBarrier();
    for (var w = WG_SOFTMAX / 2u; w > 0u; w >>= 1u) {
        if (li < w) {
            red[li] = red[li] + red[li + w];
        }
        workgroupBarrier();
    }
    let total = red[0];
    workgroupBarrier();
    // every candidate non-finite: uniform weights (as on the CPU)
    let fallback = !(total > 0.0) || !is_finite(total);
    let inv = 1.0 / total;
    let uniform_w = 1.0 / f32(samples);
    var sq = 0.0;
    for (var s = li; s < samples; s += WG_SOFTMAX) {
        let w = select(weights[base + s] * inv, uniform_w, fallback);
        weights[base + s] = w;
        sq += w * w;
    }
    red[li] = sq;
    workgroupBarrier();
    for (var w = WG_SOFTMAX / 2u; w > 0u; w >>= 1u) {
        if (li < w) {
            red[li] = red[li] + red[li + w];
        }
        workgroupBarrier();
    }
    if (li == 0u) {
        let o = (sp.slot * n + k) * 2u;
        stats[o] = best;
        stats[o + 1u] = 1.0 / red[0];
    }
}

// ---- weighted mean of the regenerated candidates and the update -------------------------
//
// One workgroup per (quad of control elements, robot): its threads stride over the samples,
// regenerate each candidate's four elements from one Philox call, and a tree reduction in
// workgroup memory sums the weighted candidates in a fixed order.

var<workgroup> red4: array<vec4<f32>, 256>;

@compute @workgroup_size(256)
fn mean_update(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) li: u32) {
    let k = wid.y;
    let q = wid.x;
    let r = tab[H_ROBOTS] + k * ROBOT_WORDS;
    let len = tab[H_HORIZON] * tab[r + R_M];
    let samples = tab[r + R_SAMPLES];
    let base = k * tab[H_S_MAX];
    let first = tab[r + R_CTRL_OFF] + 4u * q;
    let live = 4u * q < len;
    var y = vec4<f32>(0.0);
    for (var i = 0u; i < 4u; i++) {
        if (live && 4u * q + i < len) {
            y[i] = ctrl[first + i];
        }
    }
    let centre4 = y * sp.center;
    var acc = vec4<f32>(0.0);
    if (live) {
        for (var s = li; s < samples; s += WG_SOFTMAX) {
            let w = weights[base + s];
            if (w == 0.0) {
                continue;
            }
            acc += w * (sp.sigma * normals4(k, s, q) + centre4);
        }
    }
    red4[li] = acc;
    workgroupBarrier();
    for (var h = WG_SOFTMAX / 2u; h > 0u; h >>= 1u) {
        if (li < h) {
            red4[li] = red4[li] + red4[li + h];
        }
        workgroupBarrier();
    }
    if (li == 0u && live) {
        let mean = red4[0];
        for (var i = 0u; i < 4u; i++) {
            if (4u * q + i < len) {
                let score = (sp.sqrt_alpha_bar * mean[i] - y[i]) / sp.one_minus_alpha_bar;
                ctrl[first + i] = (y[i] + sp.one_minus_alpha_bar * score) / sp.sqrt_alpha;
            }
        }
    }
}

// ---- the next broadcast: every robot rolls out its iterate -------------------------------

@compute @workgroup_size(64)
fn broadcast(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x;
    if (k >= tab[H_N_ROBOTS]) {
        return;
    }
    let rb = load_robot(k);
    let horizon = tab[H_HORIZON];
    let dt = tf(H_DT);
    var st = init_state(k, rb);
    for (var t = 0u; t < horizon; t++) {
        let e0 = rb.ctrl_off + t * rb.m;
        let u0 = ctrl[e0];
        var u1 = 0.0;
        if (rb.m > 1u) {
            u1 = ctrl[e0 + 1u];
        }
        st = dyn_step(rb, st, u0, u1, dt);
        let c = centre(rb, st);
        let b = (k * horizon + t) * BCAST_FLOATS;
        bcast[b] = c.x;
        bcast[b + 1u] = c.y;
        bcast[b + 2u] = st.c;
        bcast[b + 3u] = st.s;
        bcast[b + 4u] = st.x;
        bcast[b + 5u] = st.y;
        bcast[b + 6u] = st.th;
        bcast[b + 7u] = st.z;
    }
}
