"use strict";
(function () {
const D = JSON.parse(document.getElementById("tb-data").textContent);
const T = D.t, N = T.length, T0 = T[0], T1 = T[N - 1];
const S = D.scene;
const DPR = Math.max(1, window.devicePixelRatio || 1);
const timeListeners = [];
let now = T1;

// --- small helpers ---------------------------------------------------------------------------
const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const mul = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
  a[0] * b[1] - a[1] * b[0]];
const norm = (a) => Math.sqrt(dot(a, a));
const unit = (a) => { const l = norm(a); return l > 0 ? mul(a, 1 / l) : a; };

function locate(t) {  // [i, f]: t = T[i] + f (T[i+1] - T[i])
  if (!(t > T0)) return [0, 0];
  if (t >= T1) return [N - 1, 0];
  let lo = 0, hi = N - 1;
  while (hi - lo > 1) { const m = (lo + hi) >> 1; if (T[m] <= t) lo = m; else hi = m; }
  return [lo, (t - T[lo]) / (T[hi] - T[lo])];
}
function vec(a, i) { return [a[3 * i], a[3 * i + 1], a[3 * i + 2]]; }
function vecAt(a, t) {
  const [i, f] = locate(t), u = vec(a, i);
  if (f === 0) return u;
  return add(u, mul(sub(vec(a, i + 1), u), f));
}
function valueAt(y, t) {
  const [i, f] = locate(t), a = y[i];
  if (f === 0 || a === null || y[i + 1] === null) return a;
  return a + f * (y[i + 1] - a);
}
function fmt(v) {
  if (v === null || v === undefined || !isFinite(v)) return "n/a";
  const a = Math.abs(v);
  if (a !== 0 && (a < 1e-3 || a >= 1e5)) return v.toExponential(3);
  return v.toPrecision(4).replace(/(\.\d*?[1-9])0+$/, "$1").replace(/\.0+$/, "");
}
function niceStep(span, count) {
  const raw = span / count, mag = Math.pow(10, Math.floor(Math.log10(raw))), r = raw / mag;
  return (r < 1.5 ? 1 : r < 3 ? 2 : r < 7 ? 5 : 10) * mag;
}
function ticks(lo, hi, count) {
  const step = niceStep(hi - lo, count), out = [];
  for (let v = Math.ceil(lo / step - 1e-9) * step; v <= hi + step * 1e-9; v += step) {
    out.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  }
  return { values: out, step: step };
}
function tickLabel(v, step) {
  const a = Math.abs(v);
  if (a !== 0 && (a >= 1e5 || a < 1e-3)) return v.toExponential(1);
  const dec = Math.max(0, Math.min(8, -Math.floor(Math.log10(step) + 1e-9)));
  return v.toFixed(dec);
}
function sizeCanvas(canvas) {
  const w = Math.max(50, canvas.clientWidth), h = Math.max(50, canvas.clientHeight);
  canvas.width = Math.round(w * DPR); canvas.height = Math.round(h * DPR);
  const ctx = canvas.getContext("2d");
  ctx.setTransform(DPR, 0, 0, DPR, 0, 0);
  return [ctx, w, h];
}
function setTime(t, source) {
  now = Math.min(T1, Math.max(T0, t));
  for (const f of timeListeners) if (f !== source) f(now);
}
function paintedPixels(canvas) {  // pixels that are not (near) white: was anything drawn?
  const d = canvas.getContext("2d").getImageData(0, 0, canvas.width, canvas.height).data;
  let k = 0, coloured = 0;
  for (let i = 0; i < d.length; i += 4) {
    if (d[i + 3] > 0 && (d[i] < 235 || d[i + 1] < 235 || d[i + 2] < 235)) {
      k++;
      if (Math.max(d[i], d[i + 1], d[i + 2]) - Math.min(d[i], d[i + 1], d[i + 2]) > 40) coloured++;
    }
  }
  return [k, coloured];
}

// --- the 3-D view ----------------------------------------------------------------------------
const scene = (function () {
  const canvas = document.getElementById("tb-scene");
  const pts = [];
  for (const key of ["p", "p1", "p2", "p_ref"]) {
    for (let i = 0; i < N; i++) pts.push(vec(S[key], i));
  }
  const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
  for (const q of pts) for (let j = 0; j < 3; j++) {
    if (isFinite(q[j])) { lo[j] = Math.min(lo[j], q[j]); hi[j] = Math.max(hi[j], q[j]); }
  }
  for (let j = 0; j < 3; j++) { lo[j] -= S.half; hi[j] += S.half; }
  const ground = Math.min(0, lo[2]);
  const centre = mul(add(lo, hi), 0.5);
  const radius = Math.max(0.5, 0.5 * norm(sub(hi, lo)));
  const step = niceStep(Math.max(hi[0] - lo[0], hi[1] - lo[1]), 8);
  const g0 = [Math.floor(lo[0] / step) * step, Math.floor(lo[1] / step) * step];
  const g1 = [Math.ceil(hi[0] / step) * step, Math.ceil(hi[1] / step) * step];
  const VIEWS = { iso: [-60, 24], top: [-90, 89.5], side: [-90, 2] };
  const cam = {};
  function reset(view) {
    const v = VIEWS[view || "iso"];
    cam.az = v[0] * Math.PI / 180; cam.el = v[1] * Math.PI / 180;
    cam.dist = 1.65 * radius; cam.target = centre.slice(); cam.fov = 38 * Math.PI / 180;
  }
  reset();
  let ctx = null, W = 0, H = 0, eye, fwd, right, up, focal;
  const follow = document.getElementById("tb-follow");

  function setupCamera() {
    const target = follow.checked ? vecAt(S.p, now) : cam.target;
    const ce = Math.cos(cam.el);
    eye = add(target, mul([ce * Math.cos(cam.az), ce * Math.sin(cam.az), Math.sin(cam.el)],
      cam.dist));
    fwd = unit(sub(target, eye));
    right = unit(cross(fwd, [0, 0, 1]));
    if (!(norm(right) > 0.5)) right = [1, 0, 0];
    up = cross(right, fwd);
    focal = 0.5 * H / Math.tan(cam.fov / 2);
  }
  function project(q) {
    const d = sub(q, eye), z = dot(d, fwd);
    if (!(z > 1e-3)) return null;
    const s = focal / z;
    return [W / 2 + s * dot(d, right), H / 2 - s * dot(d, up), z];
  }
  function polyline(points, style, width, dash) {
    ctx.strokeStyle = style; ctx.lineWidth = width; ctx.setLineDash(dash || []);
    ctx.beginPath();
    let pen = false;
    for (const q of points) {
      const s = q === null ? null : project(q);
      if (s === null) { pen = false; continue; }
      if (pen) ctx.lineTo(s[0], s[1]); else { ctx.moveTo(s[0], s[1]); pen = true; }
    }
    ctx.stroke(); ctx.setLineDash([]);
  }
  function dotAt(q, r, style) {
    const s = project(q);
    if (s === null) return;
    ctx.fillStyle = style; ctx.beginPath(); ctx.arc(s[0], s[1], r, 0, 2 * Math.PI); ctx.fill();
  }
  function arrow(a, b, style, width) {
    const sa = project(a), sb = project(b);
    if (sa === null || sb === null) return;
    ctx.strokeStyle = style; ctx.fillStyle = style; ctx.lineWidth = width;
    ctx.beginPath(); ctx.moveTo(sa[0], sa[1]); ctx.lineTo(sb[0], sb[1]); ctx.stroke();
    const dx = sb[0] - sa[0], dy = sb[1] - sa[1], l = Math.hypot(dx, dy);
    if (l < 2) return;
    const ux = dx / l, uy = dy / l, h = Math.min(9, 0.4 * l);
    ctx.beginPath(); ctx.moveTo(sb[0], sb[1]);
    ctx.lineTo(sb[0] - h * ux + 0.45 * h * uy, sb[1] - h * uy - 0.45 * h * ux);
    ctx.lineTo(sb[0] - h * ux - 0.45 * h * uy, sb[1] - h * uy + 0.45 * h * ux);
    ctx.closePath(); ctx.fill();
  }
  function text(q, label, style) {
    const s = project(q);
    if (s === null) return;
    ctx.fillStyle = style; ctx.fillText(label, s[0] + 3, s[1] - 3);
  }
  const onGround = (q) => [q[0], q[1], ground];
  function path(key, upto) {
    const out = [];
    for (let i = 0; i <= upto; i++) out.push(vec(S[key], i));
    return out;
  }

  function draw() {
    if (ctx === null) return;
    ctx.clearRect(0, 0, W, H);
    ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, W, H);
    setupCamera();
    ctx.font = "12px system-ui, sans-serif";
    // ground grid and axes
    const grid = [];
    for (let x = g0[0]; x <= g1[0] + 1e-9; x += step) {
      grid.push([x, g0[1], ground], [x, g1[1], ground], null);
    }
    for (let y = g0[1]; y <= g1[1] + 1e-9; y += step) {
      grid.push([g0[0], y, ground], [g1[0], y, ground], null);
    }
    polyline(grid, "#e3e3e3", 1);
    // the axes' directions, drawn in the lower left corner (they turn with the camera)
    const gx = 46, gy = H - 46, axes = [["x", [1, 0, 0], "#c62828"], ["y", [0, 1, 0], "#2e7d32"],
      ["z", [0, 0, 1], "#1565c0"]];
    ctx.lineWidth = 2;
    for (const [name, e, colour] of axes) {
      const ex = gx + 30 * dot(e, right), ey = gy - 30 * dot(e, up);
      ctx.strokeStyle = colour; ctx.fillStyle = colour;
      ctx.beginPath(); ctx.moveTo(gx, gy); ctx.lineTo(ex, ey); ctx.stroke();
      ctx.fillText(name, ex + 3 * Math.sign(ex - gx), ey + 4 * Math.sign(ey - gy) + 4);
    }
    ctx.fillStyle = "#888"; ctx.fillText("grid " + tickLabel(step, step) + " m", 10, H - 8);

    const [i, f] = locate(now);
    const at = (key) => vecAt(S[key], now);
    const p = at("p"), n = unit(at("n")), v1 = at("p1"), v2 = at("p2");
    const pr = at("p_ref");
    const bar = [sub(p, mul(n, S.half)), add(p, mul(n, S.half))];
    // shadows on the ground
    polyline(bar.map(onGround), "#d6d6d6", 4);
    dotAt(onGround(v1), 3, "#dcdcdc"); dotAt(onGround(v2), 3, "#dcdcdc");
    // paths: the reference's (whole run) and the bar centre's (so far)
    polyline(path("p_ref", N - 1), "#b4b4b4", 1.2);
    const trail = path("p", i); trail.push(p);
    polyline(trail, "#1f77b4", 1.6);
    polyline(path("p1", i).concat([v1]), "rgba(255,127,14,0.35)", 1);
    polyline(path("p2", i).concat([v2]), "rgba(44,160,44,0.35)", 1);
    // the reference pose as a ghost
    if (S.n_ref) {
      const nr = unit(vecAt(S.n_ref, now));
      ctx.lineCap = "round";
      polyline([sub(pr, mul(nr, S.half)), add(pr, mul(nr, S.half))], "rgba(130,130,130,0.45)", 7);
      ctx.lineCap = "butt";
    }
    dotAt(pr, 4, "rgba(110,110,110,0.8)");
    // cables, bar, vehicles, thrust
    polyline([v1, add(p, mul(n, S.d[0])), null, v2, add(p, mul(n, S.d[1]))], "#777", 1.2);
    ctx.lineCap = "round"; polyline(bar, "#111", 4.5); ctx.lineCap = "butt";
    dotAt(p, 3, "#111");
    const vehicles = [[v1, at("f1"), "#ff7f0e"], [v2, at("f2"), "#2ca02c"]];
    for (const [c, force, colour] of vehicles) {
      const r = unit(force);
      const helper = Math.abs(dot(n, r)) < 0.9 ? n : [0, 0, 1];
      const ea = unit(cross(r, helper)), eb = cross(r, ea);
      const a1 = mul(add(ea, eb), S.arm / Math.SQRT2), a2 = mul(sub(ea, eb), S.arm / Math.SQRT2);
      polyline([sub(c, a1), add(c, a1), null, sub(c, a2), add(c, a2)], colour, 3);
      dotAt(c, 3.5, colour);
      arrow(c, add(c, mul(force, S.force_scale)), "#d62728", 2);
    }
    // time stamp
    ctx.fillStyle = "#222"; ctx.font = "14px ui-monospace, Menlo, Consolas, monospace";
    ctx.fillText("t = " + now.toFixed(2) + " s", 10, 20);
    if (D.t_event !== null && now >= D.t_event - 1e-9) {
      ctx.fillStyle = "#c62828";
      ctx.fillText(D.status + " at t = " + fmt(D.t_event) + " s", 10, 38);
    }
  }
  function layout() { [ctx, W, H] = sizeCanvas(canvas); draw(); }

  // interaction: drag to rotate, shift-drag (or right-drag) to pan, wheel to zoom
  let drag = null;
  canvas.addEventListener("pointerdown", (e) => {
    drag = { x: e.clientX, y: e.clientY, pan: e.shiftKey || e.button === 2 };
    try { canvas.setPointerCapture(e.pointerId); } catch (err) { /* a synthetic pointer */ }
    canvas.classList.add("dragging");
  });
  canvas.addEventListener("pointermove", (e) => {
    if (drag === null) return;
    const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    drag.x = e.clientX; drag.y = e.clientY;
    if (drag.pan) {
      const s = cam.dist / focal;
      cam.target = add(cam.target, add(mul(right, -dx * s), mul(up, dy * s)));
    } else {
      cam.az -= dx * 0.008;
      cam.el = Math.max(-1.55, Math.min(1.55, cam.el + dy * 0.008));
    }
    draw();
  });
  const endDrag = () => { drag = null; canvas.classList.remove("dragging"); };
  canvas.addEventListener("pointerup", endDrag);
  canvas.addEventListener("pointercancel", endDrag);
  canvas.addEventListener("contextmenu", (e) => e.preventDefault());
  canvas.addEventListener("wheel", (e) => {
    e.preventDefault();
    const d = cam.dist * Math.exp(e.deltaY * 0.0012);
    cam.dist = Math.max(0.05 * radius, Math.min(20 * radius, d));
    draw();
  }, { passive: false });
  canvas.addEventListener("dblclick", () => { reset(); draw(); });
  for (const b of document.querySelectorAll("[data-view]")) {
    b.addEventListener("click", () => { reset(b.dataset.view); draw(); });
  }
  follow.addEventListener("change", draw);
  timeListeners.push(draw);
  return { canvas: canvas, layout: layout, draw: draw };
})();

// --- readout beside the 3-D view -------------------------------------------------------------
(function () {
  const table = document.getElementById("tb-readout");
  const cells = [];
  const head = table.insertRow(); head.insertCell().textContent = "t";
  const tcell = head.insertCell(); tcell.className = "v"; head.insertCell().textContent = "s";
  for (const r of D.readout) {
    const row = table.insertRow();
    row.insertCell().textContent = r.label;
    const c = row.insertCell(); c.className = "v"; cells.push([c, r]);
    row.insertCell().textContent = r.unit;
  }
  function update(t) {
    tcell.textContent = t.toFixed(3);
    for (const [c, r] of cells) c.textContent = fmt(valueAt(r.y, t));
  }
  timeListeners.push(update);
  update(now);
  const scale = document.getElementById("tb-scale");
  if (S.force_scale > 0) scale.textContent = "(1 m = " + fmt(1 / S.force_scale) + " N)";
})();

// --- plots -----------------------------------------------------------------------------------
function Plot(panel, parent) {
  const box = document.createElement("div"); box.className = "plot"; box.id = "plot-" + panel.id;
  // The title is an HTML heading above the canvas: it wraps instead of being cut off.
  const heading = document.createElement("h3"); heading.className = "plot-title";
  heading.textContent = panel.title;
  const canvas = document.createElement("canvas");
  canvas.setAttribute("aria-label", panel.title);
  const tip = document.createElement("div"); tip.className = "tip";
  box.appendChild(heading); box.appendChild(canvas); box.appendChild(tip);
  parent.appendChild(box);
  const hidden = new Set();
  const M = { l: 62, r: 12, t: 10, b: 34 };
  const isLog = !!panel.log;
  let ctx, W, H, base = null, ylo, yhi, legendBoxes = [], hover = null;
  const tx = (t) => M.l + (t - T0) / (T1 - T0 || 1) * (W - M.l - M.r);
  const xt = (x) => T0 + (x - M.l) / (W - M.l - M.r) * (T1 - T0);
  const fy = (v) => isLog ? Math.log10(v) : v;
  const ty = (v) => H - M.b - (fy(v) - ylo) / (yhi - ylo) * (H - M.t - M.b);

  function range() {
    let lo = Infinity, hi = -Infinity;
    for (const s of panel.series) {
      if (hidden.has(s.name)) continue;
      for (const v of s.y) {
        if (v === null || (isLog && !(v > 0))) continue;
        const w = fy(v); if (w < lo) lo = w; if (w > hi) hi = w;
      }
    }
    if (panel.zero && !isLog) { lo = Math.min(lo, 0); hi = Math.max(hi, 0); }
    if (!isFinite(lo)) { lo = 0; hi = 1; }
    if (hi - lo < 1e-12 * Math.max(1, Math.abs(hi))) {
      const d = isLog ? 0.5 : Math.max(Math.abs(hi) * 0.1, 1e-9); lo -= d; hi += d;
    }
    const pad = isLog ? 0.05 * (hi - lo) : 0.06 * (hi - lo);
    ylo = lo - pad; yhi = hi + pad;
  }
  function render() {
    [ctx, W, H] = sizeCanvas(canvas);
    range();
    ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, W, H);
    ctx.font = "11px system-ui, sans-serif"; ctx.lineWidth = 1;
    // grid and ticks
    ctx.strokeStyle = "#eee"; ctx.fillStyle = "#555";
    const xt_ = ticks(T0, T1, Math.max(3, Math.floor((W - M.l - M.r) / 80)));
    ctx.textAlign = "center"; ctx.textBaseline = "top";
    for (const v of xt_.values) {
      const x = tx(v);
      ctx.beginPath(); ctx.moveTo(x, M.t); ctx.lineTo(x, H - M.b); ctx.stroke();
      ctx.fillText(tickLabel(v, xt_.step), x, H - M.b + 4);
    }
    ctx.fillText("time (s)", (M.l + W - M.r) / 2, H - 14);
    ctx.textAlign = "right"; ctx.textBaseline = "middle";
    let yv;
    if (isLog) {
      yv = [];
      const k0 = Math.ceil(ylo), k1 = Math.floor(yhi);
      const every = Math.max(1, Math.ceil((k1 - k0 + 1) / 7));
      for (let k = k0; k <= k1; k += every) yv.push(k);
      for (const k of yv) {
        const y = H - M.b - (k - ylo) / (yhi - ylo) * (H - M.t - M.b);
        ctx.beginPath(); ctx.moveTo(M.l, y); ctx.lineTo(W - M.r, y); ctx.stroke();
        ctx.fillText("1e" + k, M.l - 5, y);
      }
    } else {
      const yt = ticks(ylo, yhi, Math.max(3, Math.floor((H - M.t - M.b) / 40)));
      for (const v of yt.values) {
        const y = ty(v);
        ctx.strokeStyle = v === 0 && panel.zero ? "#999" : "#eee";
        ctx.beginPath(); ctx.moveTo(M.l, y); ctx.lineTo(W - M.r, y); ctx.stroke();
        ctx.fillText(tickLabel(v, yt.step), M.l - 5, y);
      }
    }
    ctx.save(); ctx.translate(12, (M.t + H - M.b) / 2); ctx.rotate(-Math.PI / 2);
    ctx.textAlign = "center"; ctx.fillText(panel.ylabel, 0, 0); ctx.restore();
    ctx.strokeStyle = "#999"; ctx.strokeRect(M.l, M.t, W - M.l - M.r, H - M.t - M.b);
    // series
    ctx.save();
    ctx.beginPath(); ctx.rect(M.l, M.t, W - M.l - M.r, H - M.t - M.b); ctx.clip();
    for (const s of panel.series) {
      if (hidden.has(s.name)) continue;
      ctx.strokeStyle = s.color; ctx.lineWidth = 1.5; ctx.setLineDash(s.dash ? [5, 3] : []);
      ctx.beginPath();
      let pen = false;
      for (let i = 0; i < N; i++) {
        const v = s.y[i];
        if (v === null || (isLog && !(v > 0))) { pen = false; continue; }
        const x = tx(T[i]), y = ty(v);
        if (pen) ctx.lineTo(x, y); else { ctx.moveTo(x, y); pen = true; }
      }
      ctx.stroke();
    }
    ctx.restore(); ctx.setLineDash([]);
    // legend (the title is the heading above the canvas)
    ctx.textAlign = "left"; ctx.textBaseline = "middle";
    ctx.font = "11px system-ui, sans-serif";
    legendBoxes = [];
    let x = W - M.r - 6;
    for (let k = panel.series.length - 1; k >= 0; k--) {
      const s = panel.series[k], w = ctx.measureText(s.name).width + 24;
      x -= w;
      const y = M.t + 10;
      ctx.globalAlpha = hidden.has(s.name) ? 0.3 : 1;
      ctx.fillStyle = "rgba(255,255,255,0.85)"; ctx.fillRect(x - 2, y - 8, w, 16);
      ctx.strokeStyle = s.color; ctx.lineWidth = 2.5;
      ctx.beginPath(); ctx.moveTo(x + 2, y); ctx.lineTo(x + 16, y); ctx.stroke();
      ctx.fillStyle = "#222"; ctx.fillText(s.name, x + 19, y);
      ctx.globalAlpha = 1;
      legendBoxes.push([x - 2, y - 8, w, 16, s.name]);
    }
    base = ctx.getImageData(0, 0, canvas.width, canvas.height);
    overlay();
  }
  function cursor(t, style, width) {
    const x = tx(t);
    ctx.strokeStyle = style; ctx.lineWidth = width;
    ctx.beginPath(); ctx.moveTo(x, M.t); ctx.lineTo(x, H - M.b); ctx.stroke();
  }
  function overlay() {
    if (base === null) return;
    ctx.putImageData(base, 0, 0);
    cursor(now, "rgba(0,0,0,0.55)", 1);
    if (hover === null) { tip.style.display = "none"; return; }
    cursor(hover, "rgba(0,0,0,0.25)", 1);
    const [i, f] = locate(hover), k = f > 0.5 ? i + 1 : i;
    const lines = ["t = " + fmt(T[k]) + " s"];
    for (const s of panel.series) {
      if (hidden.has(s.name)) continue;
      lines.push(s.name + " = " + fmt(s.y[k]) + (panel.ylabel ? " " + panel.ylabel : ""));
      const v = s.y[k];
      if (v !== null && (!isLog || v > 0)) {
        ctx.fillStyle = s.color; ctx.beginPath(); ctx.arc(tx(T[k]), ty(v), 3, 0, 2 * Math.PI);
        ctx.fill();
      }
    }
    tip.textContent = lines.join("\n");
    tip.style.display = "block";
    const x = tx(hover);
    tip.style.left = (x < W / 2 ? x + 12 : x - tip.offsetWidth - 12) + "px";
    tip.style.top = (M.t + 26) + "px";
  }
  function mouse(e) {
    const r = canvas.getBoundingClientRect();
    return [e.clientX - r.left, e.clientY - r.top];
  }
  canvas.addEventListener("mousemove", (e) => {
    const [x, y] = mouse(e);
    const inLegend = legendBoxes.some(
      (b) => x >= b[0] && x <= b[0] + b[2] && y >= b[1] && y <= b[1] + b[3]);
    hover = !inLegend && x >= M.l && x <= W - M.r && y >= M.t && y <= H - M.b ? xt(x) : null;
    canvas.style.cursor = inLegend ? "pointer" : "crosshair";
    overlay();
  });
  canvas.addEventListener("mouseleave", () => { hover = null; overlay(); });
  canvas.addEventListener("click", (e) => {
    const [x, y] = mouse(e);
    for (const b of legendBoxes) {
      if (x >= b[0] && x <= b[0] + b[2] && y >= b[1] && y <= b[1] + b[3]) {
        if (hidden.has(b[4])) hidden.delete(b[4]); else hidden.add(b[4]);
        render(); return;
      }
    }
    if (x >= M.l && x <= W - M.r) setTime(xt(x), null);
  });
  timeListeners.push(overlay);
  return { canvas: canvas, layout: render };
}

const plotsBox = document.getElementById("tb-plots");
const plots = D.panels.map((panel) => Plot(panel, plotsBox));

// --- playback ----------------------------------------------------------------------------------
const slider = document.getElementById("tb-slider");
const label = document.getElementById("tb-time");
const playButton = document.getElementById("tb-play");
const speed = document.getElementById("tb-speed");
const toSlider = (t) => Math.round((t - T0) / (T1 - T0 || 1) * 10000);
function showTime(t) { slider.value = toSlider(t); label.textContent = t.toFixed(2) + " s"; }
timeListeners.push(showTime);
slider.addEventListener("input", () => setTime(T0 + slider.value / 10000 * (T1 - T0), null));
let playing = false, last = null;
function frame(stamp) {
  if (!playing) return;
  if (last !== null) setTime(now + (stamp - last) / 1000 * Number(speed.value), null);
  last = stamp;
  if (now >= T1) { pause(); return; }
  requestAnimationFrame(frame);
}
function play() {
  if (now >= T1) setTime(T0, null);
  playing = true; last = null; playButton.innerHTML = "&#10074;&#10074; pause";
  requestAnimationFrame(frame);
}
function pause() { playing = false; playButton.innerHTML = "&#9654; play"; }
playButton.addEventListener("click", () => (playing ? pause() : play()));
document.addEventListener("keydown", (e) => {
  if (e.target && (e.target.tagName === "INPUT" || e.target.tagName === "SELECT")) return;
  if (e.key === " ") { e.preventDefault(); playing ? pause() : play(); }
});

// --- layout, and the marks the browser test reads ---------------------------------------------
function layoutAll() { scene.layout(); for (const p of plots) p.layout(); }
let resizeTimer = null;
window.addEventListener("resize", () => {
  clearTimeout(resizeTimer); resizeTimer = setTimeout(layoutAll, 100);
});
layoutAll();
setTime(T1, null);
const [scenePixels] = paintedPixels(scene.canvas);
let plotsDrawn = 0;
for (const p of plots) if (paintedPixels(p.canvas)[1] > 100) plotsDrawn++;
document.body.dataset.scenePixels = String(scenePixels);
document.body.dataset.plots = String(plots.length);
document.body.dataset.plotsDrawn = String(plotsDrawn);
if (window.tbErrors.length === 0) document.body.dataset.render = "ok";
})();
