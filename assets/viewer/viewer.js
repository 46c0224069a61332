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
  const hist = D.history ? D.history.tracks.map((it) => makeTrack(it, 4, 3)) : null;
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
  const L = { dpr: 1, w: 0, h: 0, scale: 1, panels: [], top: 22, bars: [] };
  // The drawn part of the world: the plan's bounds, or the denoising view's (which hold
  // the early iterates up to a limit; bodies beyond it are marked at the edge).
  const V = { x0: 0, y0: 0, x1: 1, y1: 1, w: 1, h: 1 };
  function setView() {
    const b = st.hist && D.history ? D.history.bounds : D.bounds;
    V.x0 = b[0];
    V.y0 = b[1];
    V.x1 = b[2];
    V.y1 = b[3];
    V.w = Math.max(b[2] - b[0], 1e-3);
    V.h = Math.max(b[3] - b[1], 1e-3);
  }
  setView();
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
    const scale = Math.min(pw / V.w, (maxH - L.top) / V.h);
    const ph = V.h * scale;
    L.dpr = window.devicePixelRatio || 1;
    L.w = cssW;
    L.h = Math.ceil(ph + L.top);
    L.scale = scale;
    L.panels = shown.map((f, i) => ({ f: f, x: i * (pw + gap) + (pw - V.w * scale) / 2, y: L.top }));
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
    c.setTransform(s, 0, 0, -s, L.dpr * (pan.x - V.x0 * L.scale), L.dpr * (pan.y + V.y1 * L.scale));
  }
  // World point → CSS pixels of the canvas, on panel `pan`.
  function toScreen(pan, x, y) {
    return [pan.x + (x - V.x0) * L.scale, pan.y + (V.y1 - y) * L.scale];
  }
  // A length of 1, 2 or 5 × 10^k metres, the largest not over `m`.
  function niceLength(m) {
    const p = Math.pow(10, Math.floor(Math.log10(m)));
    for (const f of [5, 2, 1]) if (f * p <= m) return f * p;
    return p;
  }
  // A scale bar in the bottom-left corner of a panel (CSS pixels).
  function scaleBar(c, pan) {
    const len = niceLength(Math.max(90, Math.min(160, V.w * L.scale * 0.25)) / L.scale);
    const w = len * L.scale;
    const x = pan.x + 10, y = pan.y + V.h * L.scale - 10;
    const label = (len >= 1 ? String(len) : len.toFixed(-Math.floor(Math.log10(len)))) + ' m';
    c.font = '12px system-ui, sans-serif';
    c.fillStyle = 'rgba(255, 255, 255, 0.8)';
    c.fillRect(x - 5, y - 22, Math.max(w, c.measureText(label).width) + 10, 27);
    L.bars.push({ x: x, y: y, w: w, metres: len });
    c.fillStyle = '#222';
    c.fillRect(x, y - 3, w, 3);
    c.fillRect(x, y - 7, 1.5, 7);
    c.fillRect(x + w - 1.5, y - 7, 1.5, 7);
    c.textBaseline = 'alphabetic';
    c.textAlign = 'left';
    c.fillText(label, x, y - 9);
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
    L.bars = [];
    for (const pan of L.panels) {
      c.setTransform(L.dpr, 0, 0, L.dpr, 0, 0);
      c.fillStyle = '#fbfbf8';
      c.strokeStyle = '#ccc';
      c.lineWidth = 1;
      c.fillRect(pan.x, pan.y, V.w * L.scale, V.h * L.scale);
      c.strokeRect(pan.x + 0.5, pan.y + 0.5, V.w * L.scale - 1, V.h * L.scale - 1);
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
      // walls: the bodies stay on their inner side (null: an open side)
      for (const w of D.walls || []) {
        const xa = Math.max(w[0] ?? V.x0, V.x0), xb = Math.min(w[1] ?? V.x1, V.x1);
        const ya = Math.max(w[2] ?? V.y0, V.y0), yb = Math.min(w[3] ?? V.y1, V.y1);
        c.strokeStyle = '#333';
        c.lineWidth = px(3);
        c.beginPath();
        for (const x of [w[0], w[1]]) {
          if (x !== null) { c.moveTo(x, ya); c.lineTo(x, yb); }
        }
        for (const y of [w[2], w[3]]) {
          if (y !== null) { c.moveTo(xa, y); c.lineTo(xb, y); }
        }
        c.stroke();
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
      c.setTransform(L.dpr, 0, 0, L.dpr, 0, 0);
      scaleBar(c, pan);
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
  // Draw robot `r` at pose q = [x, y, θ, z]; returns its outline in world coordinates
  // (the rectangle's corners, or [centre, radius] of a disc).
  function body(c, r, q, alpha, between) {
    let outline;
    c.globalAlpha = alpha;
    c.fillStyle = r.colour;
    c.strokeStyle = '#222';
    c.lineWidth = px(1.2);
    c.setLineDash(between ? [px(3), px(2)] : []);
    c.beginPath();
    if (r.shape === 'circle') {
      c.arc(q[0], q[1], r.radius, 0, 2 * Math.PI);
      outline = { circle: [q[0], q[1], r.radius] };
    } else {
      const cs = Math.cos(q[2]), sn = Math.sin(q[2]);
      const a = -r.rear * r.length, b = (1 - r.rear) * r.length, hw = r.width / 2;
      const pts = [[a, -hw], [b, -hw], [b, hw], [a, hw]];
      outline = { corners: [] };
      for (let i = 0; i < 4; i++) {
        const u = pts[i][0], v = pts[i][1];
        const x = q[0] + u * cs - v * sn, y = q[1] + u * sn + v * cs;
        if (i === 0) c.moveTo(x, y);
        else c.lineTo(x, y);
        outline.corners.push([x, y]);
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
    return outline;
  }
  // A body beyond the view: a triangle at the edge pointing at it (world coordinates of
  // the panel's transform).
  function edgeMarker(c, r, q) {
    const m = px(9);
    const x = Math.max(V.x0 + m, Math.min(q[0], V.x1 - m));
    const y = Math.max(V.y0 + m, Math.min(q[1], V.y1 - m));
    const a = Math.atan2(q[1] - y, q[0] - x);
    const s = px(8);
    c.beginPath();
    c.moveTo(x + s * Math.cos(a), y + s * Math.sin(a));
    c.lineTo(x + s * Math.cos(a + 2.4), y + s * Math.sin(a + 2.4));
    c.lineTo(x + s * Math.cos(a - 2.4), y + s * Math.sin(a - 2.4));
    c.closePath();
    c.fillStyle = r.colour;
    c.fill();
    c.strokeStyle = '#222';
    c.lineWidth = px(1);
    c.setLineDash([]);
    c.stroke();
    return [x, y];
  }
  function inView(q) {
    return q[0] >= V.x0 && q[0] <= V.x1 && q[1] >= V.y0 && q[1] <= V.y1;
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
      ctx.rect(V.x0, V.y0, V.w, V.h);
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
        // the iterate's whole path, and each robot's body (its own shape and heading) at
        // time t along it
        const h = hist[st.iter];
        for (let k = 0; k < N; k++) {
          if (!st.visible[k]) continue;
          const r = D.robots[k];
          ctx.strokeStyle = r.colour;
          ctx.lineWidth = px(1.5);
          ctx.globalAlpha = 0.85;
          strokePath(ctx, h, k, pan.f, S, 0);
          ctx.globalAlpha = 1;
          const q = poseAt(h, k, st.t);
          for (const [f, a] of floorsAt(q[3])) {
            if (f !== pan.f) continue;
            const at = inView(q)
              ? { pan: pan, q: q, outline: body(ctx, r, q, a, a < 1) }
              : { pan: pan, q: q, edge: edgeMarker(ctx, r, q) };
            seen[k] = 1;
            if (!drawnAt[k]) drawnAt[k] = at;
          }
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
            const outline = body(ctx, D.robots[k], q, a, a < 1);
            seen[k] = 1;
            if (!drawnAt[k]) drawnAt[k] = { pan: pan, q: q, outline: outline };
          }
        }
      }
      // moving obstacles: where they really were in the execution, else as announced
      for (const m of D.moving) {
        if (m.floor !== pan.f) continue;
        const at = st.source === 'execution' && m.executed.length ? m.executed : m.plan;
        if (!at.length) continue;
        const t0 = Math.max(0, Math.min(Math.floor(st.t), at.length - 1));
        const t1 = Math.min(t0 + 1, at.length - 1);
        const a = t1 > t0 ? st.t - t0 : 0;
        const x = at[t0][0] + (at[t1][0] - at[t0][0]) * a;
        const y = at[t0][1] + (at[t1][1] - at[t0][1]) * a;
        ctx.beginPath();
        ctx.arc(x, y, m.radius, 0, 2 * Math.PI);
        ctx.fillStyle = '#c8a27a';
        ctx.fill();
        ctx.strokeStyle = '#7a5c3a';
        ctx.lineWidth = px(1.5);
        ctx.stroke();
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
    $('floorhint').hidden = false;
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
    const was = st.hist;
    st.hist = on && !!hist;
    $('showhist').checked = st.hist;
    if (st.hist !== was) {
      setView();
      layout();
    }
    requestDraw();
  }
  if (hist) {
    $('histrow').hidden = false;
    $('edgehint').hidden = false;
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
        const wx = V.x0 + (cx - pan.x) / L.scale;
        const wy = V.y1 - (cy - pan.y) / L.scale;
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
      return toScreen(a.pan, a.q[0], a.q[1]);
    },
    // The drawn body of robot k in CSS pixels of the canvas: {corners: [[x, y] × 4]} for a
    // rectangle, {circle: [x, y, r]} for a disc, {edge: [x, y]} for the marker of a body
    // beyond the view; null when not drawn.
    outline: (k) => {
      const a = drawnAt[k];
      if (!a) return null;
      if (a.edge) return { edge: toScreen(a.pan, a.edge[0], a.edge[1]) };
      if (a.outline.circle) {
        const c = a.outline.circle;
        return { circle: toScreen(a.pan, c[0], c[1]).concat([c[2] * L.scale]) };
      }
      return { corners: a.outline.corners.map((p) => toScreen(a.pan, p[0], p[1])) };
    },
    view: () => [V.x0, V.y0, V.x1, V.y1],
    // The scale bars drawn, one per panel: bottom-left end {x, y} and length w in CSS
    // pixels, and the length in metres.
    scaleBars: () => L.bars.map((b) => Object.assign({}, b)),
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
