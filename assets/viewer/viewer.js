// dmbd viewer: plays a plan (and its execution, denoising history and replanning cycles)
// from the JSON embedded in the page. Plain browser JavaScript, no libraries, no requests.
(function () {
  'use strict';

  const D = JSON.parse(document.getElementById('dmbd-data').textContent);
  const N = D.robots.length;
  const S = D.steps;
  const F = D.floors.length;
  const $ = (id) => document.getElementById(id);
  const canvas = $('view');
  const ctx = canvas.getContext('2d');

  // ---- data -------------------------------------------------------------------------
  // Tracks are delta-encoded integer thousandths per dimension (see src/viewer/page.rs).
  function decode(a, dims) {
    const out = new Float32Array(a.length);
    const acc = new Float64Array(dims);
    for (let i = 0; i < a.length; i++) {
      const d = i % dims;
      acc[d] += a[i];
      out[i] = acc[d] / 1000;
    }
    return out;
  }
  function floorOf(z) {
    let best = 0;
    for (let i = 1; i < F; i++) {
      if (Math.abs(D.floors[i] - z) < Math.abs(D.floors[best] - z)) best = i;
    }
    return best;
  }
  // Per point: the floor a trail segment ending there is drawn on.
  function floorsOf(p, dims, zi) {
    const n = p.length / dims;
    const f = new Uint8Array(n);
    for (let i = 0; i < n; i++) f[i] = floorOf(p[i * dims + zi]);
    return f;
  }
  function makeTrack(poses, dims, zi) {
    const p = poses.map((a) => decode(a, dims));
    return { p: p, f: p.map((x) => floorsOf(x, dims, zi)), dims: dims };
  }
  const plan = makeTrack(D.plan.poses, 4, 3);
  const exec = D.execution ? makeTrack(D.execution.track.poses, 4, 3) : null;
  const hist = D.history ? D.history.tracks.map((it) => makeTrack(it, 3, 2)) : null;
  const cycles = D.cycles.map((c) => ({ start: c.start, t: makeTrack(c.poses, 4, 3) }));

  // ---- state ------------------------------------------------------------------------
  const st = {
    t: 0,
    playing: false,
    speed: 4,
    visible: new Array(N).fill(true),
    trails: true,
    paths: true,
    floor: -1,
    source: exec ? 'execution' : 'plan',
    hist: false,
    iter: hist ? hist.length - 1 : 0,
    iplaying: false,
    cycle: -1,
  };
  const L = { dpr: 1, w: 0, h: 0, scale: 1, panels: [], top: 22 };
  const [bx0, by0, bx1, by1] = D.bounds;
  const worldW = Math.max(bx1 - bx0, 1e-3);
  const worldH = Math.max(by1 - by0, 1e-3);
  const staticLayer = document.createElement('canvas');
  const stats = { draw: [], interval: [], last: 0 };
  let lastDrawn = 0;
  const drawnAt = new Array(N).fill(null);

  function source() {
    return st.source === 'execution' && exec ? exec : plan;
  }
  function lastIndex(tr, k) {
    return tr.p[k].length / tr.dims - 1;
  }

  // ---- layout and the static layer -----------------------------------------------------
  function layout() {
    const shown = st.floor < 0 ? D.floors.map((_, i) => i) : [st.floor];
    const cssW = Math.max(canvas.parentElement.clientWidth, 320);
    const gap = 12;
    const pw = (cssW - gap * (shown.length - 1)) / shown.length;
    const maxH = Math.max(window.innerHeight * 0.7, 240);
    const scale = Math.min(pw / worldW, (maxH - L.top) / worldH);
    const ph = worldH * scale;
    L.dpr = window.devicePixelRatio || 1;
    L.w = cssW;
    L.h = Math.ceil(ph + L.top);
    L.scale = scale;
    L.panels = shown.map((f, i) => ({ f: f, x: i * (pw + gap) + (pw - worldW * scale) / 2, y: L.top }));
    canvas.style.height = L.h + 'px';
    canvas.width = Math.round(L.w * L.dpr);
    canvas.height = Math.round(L.h * L.dpr);
    staticLayer.width = canvas.width;
    staticLayer.height = canvas.height;
    buildStatic();
  }
  // World → canvas transform of a panel (device pixels).
  function toPanel(c, pan) {
    const s = L.scale * L.dpr;
    c.setTransform(s, 0, 0, -s, L.dpr * (pan.x - bx0 * L.scale), L.dpr * (pan.y + by1 * L.scale));
  }
  function px(n) {
    return n / L.scale; // n CSS pixels in world units
  }
  function strokePath(c, tr, k, f, upto, frac) {
    const p = tr.p[k];
    const fl = tr.f[k];
    const d = tr.dims;
    const n = Math.min(upto, p.length / d - 1);
    let pen = false;
    c.beginPath();
    for (let i = 0; i <= n; i++) {
      if (fl[i] !== f) {
        pen = false;
        continue;
      }
      const x = p[i * d], y = p[i * d + 1];
      if (pen) c.lineTo(x, y);
      else {
        c.moveTo(x, y);
        pen = true;
      }
    }
    if (pen && frac > 0 && n + 1 < p.length / d && fl[n + 1] === f) {
      const j = (n + 1) * d;
      c.lineTo(p[n * d] + (p[j] - p[n * d]) * frac, p[n * d + 1] + (p[j + 1] - p[n * d + 1]) * frac);
    }
    c.stroke();
  }
  function buildStatic() {
    const c = staticLayer.getContext('2d');
    c.setTransform(1, 0, 0, 1, 0, 0);
    c.clearRect(0, 0, staticLayer.width, staticLayer.height);
    for (const pan of L.panels) {
      c.setTransform(L.dpr, 0, 0, L.dpr, 0, 0);
      c.fillStyle = '#fbfbf8';
      c.strokeStyle = '#ccc';
      c.lineWidth = 1;
      c.fillRect(pan.x, pan.y, worldW * L.scale, worldH * L.scale);
      c.strokeRect(pan.x + 0.5, pan.y + 0.5, worldW * L.scale - 1, worldH * L.scale - 1);
      c.fillStyle = '#444';
      c.font = '13px system-ui, sans-serif';
      c.textBaseline = 'middle';
      c.fillText(F > 1 ? 'floor z = ' + D.floors[pan.f] + ' m' : D.meta.world, pan.x + 2, L.top / 2);
      toPanel(c, pan);
      for (const z of D.elevators) {
        c.fillStyle = '#f6e7a8';
        c.strokeStyle = '#c9a227';
        c.lineWidth = px(1);
        c.fillRect(z[0], z[1], z[2] - z[0], z[3] - z[1]);
        c.strokeRect(z[0], z[1], z[2] - z[0], z[3] - z[1]);
      }
      for (const o of D.obstacles) {
        if (o[3] !== pan.f) continue;
        c.beginPath();
        c.arc(o[0], o[1], o[2], 0, 2 * Math.PI);
        c.fillStyle = '#9a9a9a';
        c.fill();
        c.strokeStyle = '#555';
        c.lineWidth = px(1);
        c.stroke();
      }
      for (let k = 0; k < N; k++) {
        const r = D.robots[k];
        if (!st.visible[k]) continue;
        if (r.goal && r.goal_floor === pan.f) {
          c.strokeStyle = r.colour;
          c.lineWidth = px(1.5);
          c.setLineDash([px(4), px(3)]);
          c.beginPath();
          c.arc(r.goal[0], r.goal[1], Math.max(D.goal_tolerance, px(3)), 0, 2 * Math.PI);
          c.stroke();
          c.setLineDash([]);
          const s = px(5);
          c.beginPath();
          c.moveTo(r.goal[0] - s, r.goal[1] - s);
          c.lineTo(r.goal[0] + s, r.goal[1] + s);
          c.moveTo(r.goal[0] - s, r.goal[1] + s);
          c.lineTo(r.goal[0] + s, r.goal[1] - s);
          c.lineWidth = px(2);
          c.stroke();
        }
        if (st.paths) {
          c.globalAlpha = 0.3;
          c.strokeStyle = r.colour;
          c.lineWidth = px(1.5);
          if (exec) {
            // the plan dashed under the executed path
            c.setLineDash([px(6), px(4)]);
            strokePath(c, plan, k, pan.f, S, 0);
            c.setLineDash([]);
            strokePath(c, exec, k, pan.f, S, 0);
          } else {
            strokePath(c, plan, k, pan.f, S, 0);
          }
          c.globalAlpha = 1;
        }
      }
    }
  }

  // ---- per-frame drawing ---------------------------------------------------------------
  function poseAt(tr, k, t) {
    const p = tr.p[k];
    const d = tr.dims;
    const last = p.length / d - 1;
    const t0 = Math.max(0, Math.min(Math.floor(t), last));
    const t1 = Math.min(t0 + 1, last);
    const a = t - t0 > 0 && t1 > t0 ? t - t0 : 0;
    const i = t0 * d, j = t1 * d;
    const x = p[i] + (p[j] - p[i]) * a;
    const y = p[i + 1] + (p[j + 1] - p[i + 1]) * a;
    if (d === 3) return [x, y, 0, p[i + 2] + (p[j + 2] - p[i + 2]) * a];
    return [x, y, p[i + 2] + (p[j + 2] - p[i + 2]) * a, p[i + 3] + (p[j + 3] - p[i + 3]) * a];
  }
  // The floors a body at height z shows on, with its opacity: one floor, or the two it is
  // between (in an elevator).
  function floorsAt(z) {
    for (let i = 0; i < F; i++) if (Math.abs(D.floors[i] - z) < 1e-3) return [[i, 1]];
    let hi = 0;
    while (hi < F && D.floors[hi] < z) hi++;
    if (hi === 0 || hi === F) return [[floorOf(z), 1]];
    return [[hi - 1, 0.55], [hi, 0.55]];
  }
  function body(c, r, q, alpha, between) {
    c.globalAlpha = alpha;
    c.fillStyle = r.colour;
    c.strokeStyle = '#222';
    c.lineWidth = px(1.2);
    c.setLineDash(between ? [px(3), px(2)] : []);
    c.beginPath();
    if (r.shape === 'circle') {
      c.arc(q[0], q[1], r.radius, 0, 2 * Math.PI);
    } else {
      const cs = Math.cos(q[2]), sn = Math.sin(q[2]);
      const a = -r.rear * r.length, b = (1 - r.rear) * r.length, hw = r.width / 2;
      const pts = [[a, -hw], [b, -hw], [b, hw], [a, hw]];
      for (let i = 0; i < 4; i++) {
        const u = pts[i][0], v = pts[i][1];
        const x = q[0] + u * cs - v * sn, y = q[1] + u * sn + v * cs;
        if (i === 0) c.moveTo(x, y);
        else c.lineTo(x, y);
      }
      c.closePath();
    }
    c.globalAlpha = alpha * 0.8;
    c.fill();
    c.globalAlpha = alpha;
    c.stroke();
    c.setLineDash([]);
    // heading tick
    if (r.shape === 'rect' || q[2] !== 0) {
      const l = r.shape === 'rect' ? (1 - r.rear) * r.length : r.radius;
      c.beginPath();
      c.moveTo(q[0], q[1]);
      c.lineTo(q[0] + l * Math.cos(q[2]), q[1] + l * Math.sin(q[2]));
      c.stroke();
    }
    c.globalAlpha = 1;
  }
  function draw() {
    const t0 = performance.now();
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    ctx.drawImage(staticLayer, 0, 0);
    const tr = source();
    const ti = Math.floor(st.t);
    const frac = st.t - ti;
    const seen = new Uint8Array(N);
    for (let k = 0; k < N; k++) drawnAt[k] = null;
    for (const pan of L.panels) {
      ctx.save();
      toPanel(ctx, pan);
      ctx.beginPath();
      ctx.rect(bx0, by0, worldW, worldH);
      ctx.clip();
      if (st.cycle >= 0 && cycles[st.cycle]) {
        const cy = cycles[st.cycle];
        ctx.setLineDash([px(2), px(3)]);
        ctx.lineWidth = px(2);
        for (let k = 0; k < N; k++) {
          if (!st.visible[k]) continue;
          ctx.strokeStyle = D.robots[k].colour;
          strokePath(ctx, cy.t, k, pan.f, S, 0);
        }
        ctx.setLineDash([]);
      }
      if (st.hist && hist) {
        const h = hist[st.iter];
        ctx.lineWidth = px(1.5);
        for (let k = 0; k < N; k++) {
          if (!st.visible[k]) continue;
          const r = D.robots[k];
          ctx.strokeStyle = r.colour;
          ctx.globalAlpha = 0.85;
          strokePath(ctx, h, k, pan.f, S, 0);
          ctx.globalAlpha = 1;
          const q = poseAt(h, k, st.t);
          if (floorOf(q[3]) !== pan.f) continue;
          ctx.beginPath();
          ctx.arc(q[0], q[1], Math.max(r.reach * 0.35, px(3)), 0, 2 * Math.PI);
          ctx.fillStyle = r.colour;
          ctx.fill();
          ctx.strokeStyle = '#222';
          ctx.lineWidth = px(1);
          ctx.stroke();
          ctx.lineWidth = px(1.5);
          seen[k] = 1;
          if (!drawnAt[k]) drawnAt[k] = { pan: pan, q: q };
        }
      } else {
        if (st.trails) {
          ctx.lineWidth = px(2.5);
          for (let k = 0; k < N; k++) {
            if (!st.visible[k]) continue;
            ctx.strokeStyle = D.robots[k].colour;
            strokePath(ctx, tr, k, pan.f, ti, frac);
          }
        }
        for (let k = 0; k < N; k++) {
          if (!st.visible[k]) continue;
          const q = poseAt(tr, k, st.t);
          for (const [f, a] of floorsAt(q[3])) {
            if (f !== pan.f) continue;
            body(ctx, D.robots[k], q, a, a < 1);
            seen[k] = 1;
            if (!drawnAt[k]) drawnAt[k] = { pan: pan, q: q };
          }
        }
      }
      // contact markers: a ring from the first contact on, filled while it lasts
      for (const c of D.contacts) {
        if (c.floor !== pan.f || c.step > ti) continue;
        if (st.source === 'plan' && c.source === 'execution') continue;
        if (st.source === 'execution' && c.source === 'plan' && exec) continue;
        const active = ti < c.step + c.steps;
        ctx.beginPath();
        ctx.arc(c.x, c.y, px(7), 0, 2 * Math.PI);
        if (active) {
          ctx.fillStyle = 'rgba(224, 0, 0, 0.35)';
          ctx.fill();
        }
        ctx.strokeStyle = '#e00000';
        ctx.lineWidth = px(2.5);
        ctx.stroke();
      }
      ctx.restore();
    }
    ctx.setTransform(L.dpr, 0, 0, L.dpr, 0, 0);
    ctx.fillStyle = '#222';
    ctx.font = '13px system-ui, sans-serif';
    ctx.textBaseline = 'middle';
    ctx.textAlign = 'right';
    const label = st.hist && hist ? 'denoising step ' + D.history.steps[st.iter] + ' · ' : '';
    ctx.fillText(label + 't = ' + (st.t * D.dt).toFixed(2) + ' s', L.w - 4, L.top / 2);
    ctx.textAlign = 'left';
    let n = 0;
    for (let k = 0; k < N; k++) n += seen[k];
    lastDrawn = n;
    stats.draw.push(performance.now() - t0);
    if (stats.draw.length > 2000) stats.draw.shift();
  }

  // ---- controls ------------------------------------------------------------------------
  const time = $('time');
  const tlabel = $('tlabel');
  time.max = String(S - 1);
  function showTime() {
    const i = Math.floor(st.t);
    if (time.value !== String(i)) time.value = String(i);
    tlabel.textContent = 'step ' + i + ' / ' + (S - 1) + ' · ' + (st.t * D.dt).toFixed(2) + ' s';
  }
  function setTime(t) {
    st.t = Math.max(0, Math.min(t, S - 1));
    showTime();
    requestDraw();
  }
  let pending = false;
  function requestDraw() {
    if (pending) return;
    pending = true;
    requestAnimationFrame(frame);
  }
  function frame(now) {
    pending = false;
    if (st.playing) {
      if (stats.last) stats.interval.push(now - stats.last);
      if (stats.interval.length > 2000) stats.interval.shift();
      const dt = stats.last ? Math.min((now - stats.last) / 1000, 0.1) : 0;
      stats.last = now;
      st.t += (dt * st.speed) / D.dt;
      if (st.t >= S - 1) {
        st.t = S - 1;
        setPlaying(false);
      }
      showTime();
    }
    if (st.iplaying && hist) {
      if (!frame.ilast || now - frame.ilast > 250) {
        frame.ilast = now;
        if (st.iter >= hist.length - 1) st.iplaying = false;
        else setIter(st.iter + 1);
        $('iplay').textContent = st.iplaying ? 'pause' : 'play';
      }
    }
    draw();
    if (st.playing || st.iplaying) requestDraw();
  }
  function setPlaying(on) {
    st.playing = on;
    stats.last = 0;
    $('play').textContent = on ? 'pause' : 'play';
    if (on) {
      if (st.t >= S - 1) st.t = 0;
      requestDraw();
    }
  }
  $('play').addEventListener('click', () => setPlaying(!st.playing));
  $('first').addEventListener('click', () => setTime(0));
  $('last').addEventListener('click', () => setTime(S - 1));
  $('prev').addEventListener('click', () => setTime(Math.ceil(st.t) - 1));
  $('next').addEventListener('click', () => setTime(Math.floor(st.t) + 1));
  time.addEventListener('input', () => setTime(Number(time.value)));
  $('speed').addEventListener('change', (e) => (st.speed = Number(e.target.value)));
  $('trails').addEventListener('change', (e) => {
    st.trails = e.target.checked;
    requestDraw();
  });
  $('paths').addEventListener('change', (e) => {
    st.paths = e.target.checked;
    buildStatic();
    requestDraw();
  });
  if (F > 1) {
    $('floorbox').hidden = false;
    const sel = $('floor');
    sel.add(new Option('side by side', '-1'));
    D.floors.forEach((z, i) => sel.add(new Option('z = ' + z + ' m', String(i))));
    sel.addEventListener('change', () => {
      st.floor = Number(sel.value);
      layout();
      requestDraw();
    });
  }
  if (exec) {
    $('sourcebox').hidden = false;
    $('source').addEventListener('change', (e) => {
      st.source = e.target.value;
      requestDraw();
    });
  }
  if (cycles.length) {
    $('cyclebox').hidden = false;
    const sel = $('cycle');
    sel.add(new Option('none', '-1'));
    cycles.forEach((c, i) => sel.add(new Option((i + 1) + ' (from step ' + c.start + ')', String(i))));
    sel.addEventListener('change', () => {
      st.cycle = Number(sel.value);
      requestDraw();
    });
  }
  const iter = $('iter');
  function setIter(i) {
    if (!hist) return;
    st.iter = Math.max(0, Math.min(Math.round(i), hist.length - 1));
    iter.value = String(st.iter);
    $('ilabel').textContent =
      'iterate ' + (st.iter + 1) + ' / ' + hist.length + ' · step ' + D.history.steps[st.iter];
    requestDraw();
  }
  function showHist(on) {
    st.hist = on && !!hist;
    $('showhist').checked = st.hist;
    requestDraw();
  }
  if (hist) {
    $('histrow').hidden = false;
    iter.max = String(hist.length - 1);
    iter.addEventListener('input', () => {
      showHist(true);
      setIter(Number(iter.value));
    });
    $('showhist').addEventListener('change', (e) => showHist(e.target.checked));
    $('iplay').addEventListener('click', () => {
      if (st.iplaying) st.iplaying = false;
      else {
        showHist(true);
        if (st.iter >= hist.length - 1) setIter(0);
        st.iplaying = true;
        frame.ilast = 0;
      }
      $('iplay').textContent = st.iplaying ? 'pause' : 'play';
      requestDraw();
    });
    setIter(st.iter);
  }
  document.addEventListener('keydown', (e) => {
    const tag = e.target && e.target.tagName;
    if (tag === 'INPUT' || tag === 'SELECT' || tag === 'BUTTON') return;
    if (e.key === ' ') setPlaying(!st.playing);
    else if (e.key === 'ArrowLeft') setTime(Math.ceil(st.t) - 1);
    else if (e.key === 'ArrowRight') setTime(Math.floor(st.t) + 1);
    else if (e.key === 'Home') setTime(0);
    else if (e.key === 'End') setTime(S - 1);
    else return;
    e.preventDefault();
  });

  // ---- side panel: meta, robots, contacts -----------------------------------------------
  const m = D.meta;
  const metaBits = [
    N + ' robots',
    'T = ' + (S - 1) + ', dt = ' + D.dt + ' s',
    'planning ' + m.planning_time_s.toFixed(3) + ' s',
  ];
  const meta = $('meta');
  const verdict = document.createElement('span');
  verdict.className = m.success ? 'ok' : 'bad';
  verdict.textContent = m.success ? 'plan: SUCCESS' : 'plan: FAILED';
  meta.append(verdict, ' · ' + metaBits.join(' · '));
  if (D.execution) {
    const x = document.createElement('span');
    x.className = D.execution.success ? 'ok' : 'bad';
    x.textContent = ' · execution (' + D.execution.mode + '): ' + (D.execution.success ? 'SUCCESS' : 'FAILED');
    meta.append(x);
  }
  if (D.history) meta.append(' · denoising history: ' + D.history.steps.length + ' iterates');
  const list = $('robots');
  const boxes = [];
  D.robots.forEach((r, k) => {
    const li = document.createElement('li');
    const box = document.createElement('input');
    box.type = 'checkbox';
    box.checked = true;
    box.id = 'robot-' + k;
    box.addEventListener('change', () => setVisible(k, box.checked));
    const sw = document.createElement('span');
    sw.className = 'sw';
    sw.style.background = r.colour;
    const lab = document.createElement('label');
    lab.htmlFor = box.id;
    const gd = D.plan.goal_dist[k];
    lab.textContent = r.name + (gd.length ? ' · ' + (gd[gd.length - 1] / 1000).toFixed(2) + ' m to goal' : '');
    li.append(box, sw, lab);
    list.append(li);
    boxes.push(box);
  });
  function setVisible(k, on) {
    st.visible[k] = on;
    boxes[k].checked = on;
    buildStatic();
    requestDraw();
  }
  $('all').addEventListener('click', () => D.robots.forEach((_, k) => setVisible(k, true)));
  $('none').addEventListener('click', () => D.robots.forEach((_, k) => setVisible(k, false)));
  const cl = $('contacts');
  if (!D.contacts.length) cl.textContent = 'none';
  D.contacts.slice(0, 200).forEach((c) => {
    const li = document.createElement('li');
    li.textContent = 'step ' + c.step + ': ' + c.label + ', ' + c.steps + ' steps';
    li.addEventListener('click', () => {
      setPlaying(false);
      setTime(c.step);
    });
    cl.append(li);
  });

  // ---- hover tooltip ---------------------------------------------------------------------
  const tip = $('tip');
  canvas.addEventListener('mousemove', (e) => {
    const rect = canvas.getBoundingClientRect();
    const cx = e.clientX - rect.left, cy = e.clientY - rect.top;
    let best = -1, bestD = Infinity;
    for (let k = 0; k < N; k++) {
      const at = drawnAt[k];
      if (!at) continue;
      for (const pan of L.panels) {
        const wx = bx0 + (cx - pan.x) / L.scale;
        const wy = by1 - (cy - pan.y) / L.scale;
        const q = at.q;
        const onPanel = floorsAt(q[3]).some(([f]) => f === pan.f);
        if (!onPanel) continue;
        const d = Math.hypot(wx - q[0], wy - q[1]);
        if (d <= Math.max(D.robots[k].reach, px(6)) && d < bestD) {
          best = k;
          bestD = d;
        }
      }
    }
    if (best < 0) {
      tip.hidden = true;
      return;
    }
    const tr = source() === exec ? D.execution.track : D.plan;
    const i = Math.min(Math.round(st.t), tr.speed[best].length - 1);
    const q = drawnAt[best].q;
    const gd = tr.goal_dist[best];
    tip.textContent =
      D.robots[best].name +
      ' · step ' + i +
      ' · speed ' + (tr.speed[best][i] / 1000).toFixed(2) + ' m/s' +
      (gd.length ? ' · goal ' + (gd[i] / 1000).toFixed(2) + ' m' : '') +
      (F > 1 ? ' · z ' + q[3].toFixed(2) + ' m' : '');
    tip.hidden = false;
    tip.style.left = Math.min(cx + 12, L.w - tip.offsetWidth - 4) + 'px';
    tip.style.top = cy + 12 + 'px';
  });
  canvas.addEventListener('mouseleave', () => (tip.hidden = true));

  // ---- a read-only hook for tests and the curious ------------------------------------------
  function pct(a, p) {
    if (!a.length) return 0;
    const s = a.slice().sort((x, y) => x - y);
    return s[Math.min(s.length - 1, Math.floor(p * s.length))];
  }
  function mean(a) {
    return a.length ? a.reduce((x, y) => x + y, 0) / a.length : 0;
  }
  window.__dmbd = Object.freeze({
    robots: N,
    steps: S,
    floors: F,
    iterations: hist ? hist.length : 0,
    hasExecution: !!exec,
    drawn: () => lastDrawn,
    time: () => st.t,
    playing: () => st.playing,
    setTime: (t) => {
      setTime(t);
      draw();
    },
    positions: () => drawnAt.map((a) => (a ? [a.q[0], a.q[1], a.q[3]] : null)),
    screen: (k) => {
      const a = drawnAt[k];
      if (!a) return null;
      return [a.pan.x + (a.q[0] - bx0) * L.scale, a.pan.y + (by1 - a.q[1]) * L.scale];
    },
    setVisible: (k, on) => {
      setVisible(k, on);
      draw();
    },
    showHistory: (on) => {
      showHist(on);
      draw();
    },
    setIteration: (i) => {
      setIter(i);
      draw();
    },
    iteration: () => st.iter,
    redraw: () => draw(),
    checksum: () => {
      const px = ctx.getImageData(0, 0, canvas.width, canvas.height).data;
      let h = 0;
      for (let i = 0; i < px.length; i += 4) h = (h * 31 + px[i] + 7 * px[i + 1] + 13 * px[i + 2]) >>> 0;
      return h;
    },
    pixel: (x, y) => Array.from(ctx.getImageData(Math.round(x * L.dpr), Math.round(y * L.dpr), 1, 1).data),
    resetStats: () => {
      stats.draw.length = 0;
      stats.interval.length = 0;
    },
    frameStats: () => ({
      frames: stats.draw.length,
      drawMeanMs: mean(stats.draw),
      drawP95Ms: pct(stats.draw, 0.95),
      drawMaxMs: pct(stats.draw, 1),
      intervalMeanMs: mean(stats.interval),
      intervalP95Ms: pct(stats.interval, 0.95),
    }),
    play: () => setPlaying(true),
    pause: () => setPlaying(false),
    setSpeed: (s) => {
      st.speed = s;
    },
  });

  window.addEventListener('resize', () => {
    layout();
    draw();
  });
  layout();
  showTime();
  draw();
})();
