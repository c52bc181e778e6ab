// armnav player: the workspace, the arm through a run, linked plots; in the viewer also editing.
// It draws what the server sends (armnav.viewer.payload): frames already spaced on the
// animation's time scale, joint positions already computed. No dynamics or kinematics here.
(() => {
  "use strict";
  const NS = "http://www.w3.org/2000/svg";
  const W = 640, H = 560;                     // the workspace's viewBox, in pixels
  const COLORS = { landmark: "#1f77b4", target: "#d62728", obstacle: "#4d4d4d", path: "#2ca02c",
                   arm: "#111", goal: "#ff7f0e" };
  // several arms ([[arms]]): each arm's landmarks, target, path and links in its own colour (as the figures)
  const ARM_COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#bcbd22", "#17becf"];
  const armColor = (a) => ARM_COLORS[a % ARM_COLORS.length];
  const OPTIONAL_TABLES = ["workspace"];   // a table the form shows that a scenario need not have
  const $ = (id) => document.getElementById(id);
  const boot = JSON.parse($("armnav-boot").textContent);
  const EDIT = boot.mode === "viewer";

  const S = {
    scenario: null, schema: null, run: null,
    frame: 0, u: 1, playing: false, last: 0,
    view: null, items: [], inputs: new Map(),
    edited: null, inflight: null, seq: 0, runs: 0, timer: 0, dragging: null, waiters: [],
    live: false,
  };

  // -- small DOM helpers ------------------------------------------------------------------
  function svg(tag, attrs, parent) {
    const e = document.createElementNS(NS, tag);
    for (const k in attrs || {}) e.setAttribute(k, attrs[k]);
    if (parent) parent.appendChild(e);
    return e;
  }
  function html(tag, attrs, ...children) {
    const e = document.createElement(tag);
    for (const k in attrs || {}) {
      if (k.startsWith("on")) e.addEventListener(k.slice(2), attrs[k]);
      else if (k === "text") e.textContent = attrs[k];
      else e.setAttribute(k, attrs[k]);
    }
    for (const c of children) if (c != null) e.append(c);
    return e;
  }
  const fmtNum = (v) => (typeof v === "number" ? (Number.isInteger(v) ? v.toFixed(1) : String(v)) : String(v));
  function fmt(v) {
    if (v === undefined || v === null) return "";
    if (Array.isArray(v)) return "[" + v.map(fmt).join(", ") + "]";
    if (typeof v === "number") return fmtNum(v);
    return String(v);
  }
  const round3 = (x) => Math.round(x * 1000) / 1000;
  const sum = (a) => a.reduce((s, x) => s + x, 0);

  // -- world <-> screen -------------------------------------------------------------------
  // a scenario of several arms is its [[arms]] tables, each drawn as a one-arm scene; one arm is itself
  const many = () => !!(S.scenario && Array.isArray(S.scenario.arms));
  function scenes() {
    const sc = S.scenario;
    return many() ? sc.arms.map((a) => ({ arm: a, landmarks: a.landmarks || [], target: a.target })) : [sc];
  }
  // the run's per-arm records: every arm's of a run of several, else the run itself
  const records = (run) => (run.arms ? run.arms : [run]);
  function computeView() {
    let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
    const grow = (c, r) => { x0 = Math.min(x0, c[0] - r); x1 = Math.max(x1, c[0] + r);
                             y0 = Math.min(y0, c[1] - r); y1 = Math.max(y1, c[1] + r); };
    for (const s of scenes()) grow(s.arm.base, sum(s.arm.lengths));
    for (const d of disks()) grow(d.center, d.radius);
    for (const o of S.scenario.obstacles || []) {
      const corners = shapeOf(o);   // a polygon's vertices, a wall's ends; null for a disk
      if (corners) for (const v of corners) grow(v, o.safety || 0);
      else grow(o.center, o.radius + (o.safety || 0));
    }
    const box = boxOf(S.scenario);
    if (box) { grow([box[0][0], box[1][0]], 0); grow([box[0][1], box[1][1]], 0); }
    const pad = 0.04 * Math.max(x1 - x0, y1 - y0);
    x0 -= pad; x1 += pad; y0 -= pad; y1 += pad;
    const k = Math.min(W / (x1 - x0), H / (y1 - y0));
    S.view = { k, ox: (W - k * (x1 - x0)) / 2 - k * x0, oy: (H - k * (y1 - y0)) / 2 + k * y1 };
  }
  const sx = (x) => S.view.ox + S.view.k * x;
  const sy = (y) => S.view.oy - S.view.k * y;
  function toWorld(ev) {
    const ws = $("workspace");
    const pt = ws.createSVGPoint();
    pt.x = ev.clientX; pt.y = ev.clientY;
    const p = pt.matrixTransform(ws.getScreenCTM().inverse());
    return [(p.x - S.view.ox) / S.view.k, (S.view.oy - p.y) / S.view.k];
  }
  function disks() {
    return scenes().flatMap((s) => [...(s.landmarks || []), s.target]);
  }
  // an [[obstacles]] table is a disk (center), a convex polygon (polygon) or a wall (segment):
  // the points of a polygon or a wall, finite [x, y] only (a half-typed edit draws what it can); null for a disk
  const finitePoint = (v) => Array.isArray(v) && v.length === 2 && v.every(Number.isFinite);
  const shapeKey = (o) => (Array.isArray(o.polygon) ? "polygon" : Array.isArray(o.segment) ? "segment" : null);
  function shapeOf(o) {
    const key = shapeKey(o);
    return key ? o[key].filter(finitePoint) : null;
  }
  // [workspace] bounds = [[xmin, xmax], [ymin, ymax]], or null
  function boxOf(sc) {
    const b = sc.workspace && sc.workspace.bounds;
    return Array.isArray(b) && b.length === 2 && b.every(finitePoint) ? b : null;
  }

  // -- the scene: what the scenario places (rebuilt when objects come or go) ----------------
  function drawScene() {
    const ws = $("workspace");
    ws.replaceChildren();
    S.items = [];
    const sc = S.scenario;
    const g = (id) => svg("g", { id }, ws);
    const grid = g("grid"), reach = g("reach"), obs = g("obstacles"), dk = g("disks");
    g("run"); g("arm"); const hd = g("handles");
    drawGrid(grid);
    const several = many();
    const box = svg("rect", { fill: "none", stroke: "#000", "stroke-width": 1.5, "data-testid": "workspace-box" }, obs);
    S.items.push(() => {   // the workspace box every joint stays inside
      const b = boxOf(sc);
      box.style.display = b ? "" : "none";
      if (!b) return;
      box.setAttribute("x", sx(b[0][0])); box.setAttribute("y", sy(b[1][1]));
      box.setAttribute("width", (b[0][1] - b[0][0]) * S.view.k); box.setAttribute("height", (b[1][1] - b[1][0]) * S.view.k);
    });
    S.obstacleAt = [];
    let disk = 0;   // moving disks are placed by their index among the disks (the run's obstacle_centers)
    (sc.obstacles || []).forEach((o, i) => {
      if (shapeKey(o)) { drawShape(o, i, obs, hd); return; }
      const d = disk++;
      const safety = svg("circle", { fill: "none", stroke: COLORS.obstacle, "stroke-dasharray": "3 3" }, obs);
      const body = svg("circle", { fill: COLORS.obstacle, "fill-opacity": 0.55, stroke: COLORS.obstacle,
                                   class: "handle", "data-testid": `obstacle-${i + 1}`, "data-path": `obstacles[${i}]` }, hd);
      const label = svg("text", { fill: "#fff", "text-anchor": "middle", "dominant-baseline": "central",
                                  "pointer-events": "none" }, hd);
      label.textContent = `O${i + 1}`;
      S.obstacleAt[d] = (x, y) => {   // a moving obstacle is drawn where it is at the frame's time
        for (const c of [body, safety]) { c.setAttribute("cx", sx(x)); c.setAttribute("cy", sy(y)); }
        label.setAttribute("x", sx(x)); label.setAttribute("y", sy(y));
      };
      S.items.push(() => {
        const [x, y] = o.center;
        for (const [c, r] of [[body, o.radius], [safety, o.radius + (o.safety || 0)]]) {
          c.setAttribute("cx", sx(x)); c.setAttribute("cy", sy(y)); c.setAttribute("r", Math.max(r * S.view.k, 3));
        }
        safety.style.display = o.safety ? "" : "none";
        label.setAttribute("x", sx(x)); label.setAttribute("y", sy(y));
      });
      draggable(body, o, `obstacles[${i}]`);
    });
    scenes().forEach((one, a) => {
      const tag = several ? `arm-${a + 1}-` : "", where = several ? `arms[${a}].` : "";
      const name = several ? `arm ${a + 1} ` : "";
      const ring = svg("circle", { fill: "none", stroke: several ? armColor(a) : "#bbb", "stroke-opacity": several ? 0.5 : 1,
                                   "stroke-dasharray": "4 4" }, reach);
      const dead = svg("circle", { fill: "#f1f1f1", stroke: "none" }, reach);
      S.items.push(() => {
        const L = sum(one.arm.lengths), inner = Math.max(0, 2 * Math.max(...one.arm.lengths) - L);
        for (const [c, r] of [[ring, L], [dead, inner]]) {
          c.setAttribute("cx", sx(one.arm.base[0])); c.setAttribute("cy", sy(one.arm.base[1]));
          c.setAttribute("r", r * S.view.k);
        }
      });
      const all = [...(one.landmarks || []), one.target];
      all.forEach((d, i) => {
        const isTarget = i === all.length - 1;
        const color = several ? armColor(a) : isTarget ? COLORS.target : COLORS.landmark;
        const disk = svg("circle", { fill: color, "fill-opacity": several ? 0.22 : 0.3, stroke: color, "stroke-width": 1 }, dk);
        const handle = svg("circle", { fill: color, "fill-opacity": 0.01, stroke: color, "stroke-width": 1.5,
                                       class: "handle", "data-testid": tag + (isTarget ? "target" : `landmark-${i + 1}`),
                                       "data-path": where + (isTarget ? "target" : `landmarks[${i}]`) }, hd);
        const mark = svg("path", { stroke: color, "stroke-width": 1.5, fill: "none", "pointer-events": "none" }, hd);
        const label = svg("text", { fill: color, "pointer-events": "none" }, hd);
        label.textContent = name + (isTarget ? "target" : several ? `LM${i + 1}` : `${i + 1}`);
        S.items.push(() => {
          const X = sx(d.center[0]), Y = sy(d.center[1]);
          disk.setAttribute("cx", X); disk.setAttribute("cy", Y); disk.setAttribute("r", d.radius * S.view.k);
          handle.setAttribute("cx", X); handle.setAttribute("cy", Y);
          handle.setAttribute("r", Math.max(d.radius * S.view.k, 9));
          mark.setAttribute("d", isTarget ? `M${X - 4},${Y - 4}L${X + 4},${Y + 4}M${X - 4},${Y + 4}L${X + 4},${Y - 4}`
                                          : `M${X - 4},${Y}L${X + 4},${Y}M${X},${Y - 4}L${X},${Y + 4}`);
          label.setAttribute("x", X + Math.max(d.radius * S.view.k, 9) + 2);
          label.setAttribute("y", Y - 6);
        });
        draggable(handle, d, where + (isTarget ? "target" : `landmarks[${i}]`));
      });
      const base = svg("rect", { width: 14, height: 14, fill: several ? armColor(a) : "#000", class: "handle",
                                 "data-testid": tag + "base", "data-path": where + "arm.base" }, hd);
      S.items.push(() => { base.setAttribute("x", sx(one.arm.base[0]) - 7); base.setAttribute("y", sy(one.arm.base[1]) - 7); });
      draggable(base, one.arm, several ? `arms[${a}]` : "arm", "base");
    });
    updateScene();
    if (S.run) drawRun();
  }

  // a polygon (filled, as a disk) or a wall (a thick segment), O<i+1> as in the form, dragged
  // whole (every vertex, both ends); its safety distance a faint band round it (a stroke of width
  // 2 x safety with round joins and caps: its outer edge is the grown shape)
  function drawShape(o, i, under, over) {
    const key = shapeKey(o), wall = key === "segment", tag = wall ? "polyline" : "polygon";
    const band = svg(tag, { fill: "none", stroke: COLORS.obstacle, "stroke-opacity": 0.2, "stroke-linejoin": "round",
                            "stroke-linecap": "round" }, under);
    const body = svg(tag, wall ? { fill: "none", stroke: COLORS.obstacle, "stroke-width": 6, "stroke-linecap": "round" }
                               : { fill: COLORS.obstacle, "fill-opacity": 0.55, stroke: COLORS.obstacle, "stroke-linejoin": "round" }, over);
    body.setAttribute("class", "handle");
    body.setAttribute("data-testid", `obstacle-${i + 1}`);
    body.setAttribute("data-path", `obstacles[${i}]`);
    body.setAttribute("data-kind", wall ? "wall" : "polygon");
    const label = svg("text", { fill: wall ? COLORS.obstacle : "#fff", "text-anchor": "middle", "dominant-baseline": "central",
                                "pointer-events": "none" }, over);
    label.textContent = `O${i + 1}`;
    S.items.push(() => {
      const v = shapeOf(o);
      const points = v.map((p) => `${sx(p[0]).toFixed(1)},${sy(p[1]).toFixed(1)}`).join(" ");
      body.setAttribute("points", points); band.setAttribute("points", points);
      band.setAttribute("stroke-width", 2 * (o.safety || 0) * S.view.k);
      band.style.display = o.safety ? "" : "none";
      const mid = v.length ? [sum(v.map((p) => p[0])) / v.length, sum(v.map((p) => p[1])) / v.length] : [0, 0];
      label.setAttribute("x", sx(mid[0]) + (wall ? 10 : 0)); label.setAttribute("y", sy(mid[1]) - (wall ? 10 : 0));
    });
    draggable(body, o, `obstacles[${i}]`, key);
  }

  function drawGrid(parent) {
    // light lines every "nice" step of world units, labelled at the edges
    const k = S.view.k, span = W / k;
    // (tenths and hundredths too: OMPL's problems live in a box 1.25 wide)
    const step = [0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1, 2, 5, 10, 20, 50, 100, 200, 500, 1000].find((s) => span / s <= 12) ||
                 10 ** Math.ceil(Math.log10(span / 10));
    const label = (v) => String(Number(v.toFixed(6)));   // 0.30000000000000004 is 0.3
    const xw0 = -S.view.ox / k, xw1 = (W - S.view.ox) / k, yw0 = (S.view.oy - H) / k, yw1 = S.view.oy / k;
    for (let i = Math.ceil(xw0 / step); i * step <= xw1; i++) {   // integer counts: no drift in the steps
      const x = i * step;
      svg("line", { x1: sx(x), x2: sx(x), y1: 0, y2: H, stroke: "#eee" }, parent);
      svg("text", { x: sx(x) + 2, y: H - 3, fill: "#aaa" }, parent).textContent = label(x);
    }
    for (let i = Math.ceil(yw0 / step); i * step <= yw1; i++) {
      const y = i * step;
      svg("line", { y1: sy(y), y2: sy(y), x1: 0, x2: W, stroke: "#eee" }, parent);
      svg("text", { x: 2, y: sy(y) - 2, fill: "#aaa" }, parent).textContent = label(y);
    }
  }

  function updateScene() {
    for (const f of S.items) f();
    for (const [path, input] of S.inputs) {
      if (document.activeElement === input) continue;
      const v = getPath(path);
      if (input.type === "checkbox") input.checked = !!v;
      else input.value = fmt(v);
    }
  }

  // -- the run: path, arm at the current frame, plots ---------------------------------------
  function pts(flat, from, to) {
    let s = "";
    for (let i = from; i < to; i += 2) s += `${sx(flat[i]).toFixed(1)},${sy(flat[i + 1]).toFixed(1)} `;
    return s;
  }
  function eePoints(rec, upto) {
    let s = "";
    for (let k = 0; k <= upto; k++) { const p = rec.end_effector[k]; s += `${sx(p[0]).toFixed(1)},${sy(p[1]).toFixed(1)} `; }
    return s;
  }
  function drawRun() {
    const run = S.run, g = $("run"), a = $("arm");
    if (!g) return;
    g.replaceChildren(); a.replaceChildren();
    const several = !!run.arms;
    S.drawn = records(run).map((rec, i) => {
      // one arm keeps its ids (path-full, path-done, goal, links, joints); arm a of several is arm-a-...
      const id = (name) => (several ? `arm-${i + 1}-${name}` : name);
      const path = several ? armColor(i) : COLORS.path, ink = several ? armColor(i) : COLORS.arm;
      svg("polyline", { id: id("path-full"), points: eePoints(rec, run.frames - 1), fill: "none", stroke: path,
                        "stroke-opacity": 0.35, "stroke-width": 1.2 }, g);
      const done = svg("polyline", { id: id("path-done"), fill: "none", stroke: path, "stroke-width": 2 }, g);
      const f0 = rec.joint_positions[0];   // the start pose, faint
      svg("polyline", { points: pts(f0, 0, f0.length), fill: "none", stroke: several ? ink : "#888",
                        "stroke-opacity": 0.45, "stroke-width": 2, "stroke-dasharray": "5 3" }, g);
      const p0 = rec.end_effector[0];
      svg("circle", { cx: sx(p0[0]), cy: sy(p0[1]), r: 4, fill: path }, g);
      const goal = svg("circle", { id: id("goal"), fill: "none", stroke: COLORS.goal, "stroke-width": 2 }, g);
      // an arm's link_radius r > 0: its links' thickness, a faint stroke 2r wide (round caps and joins:
      // the union of the links' capsules)
      const radius = (several ? (run.scenario.arms[i] || {}).link_radius : run.scenario.arm.link_radius) || 0;
      const body = radius > 0 ? svg("polyline", { id: id("body"), "data-testid": several ? `arm-${i + 1}-body` : "arm-body",
                                                  fill: "none", stroke: ink, "stroke-opacity": 0.2,
                                                  "stroke-width": 2 * radius * S.view.k, "stroke-linejoin": "round",
                                                  "stroke-linecap": "round" }, a) : null;
      const links = svg("polyline", { id: id("links"), "data-testid": several ? `arm-${i + 1}` : "arm", fill: "none",
                                      stroke: ink, "stroke-width": 3, "stroke-linejoin": "round", "stroke-linecap": "round" }, a);
      const joints = svg("g", { id: id("joints"), fill: "#fff", stroke: ink, "stroke-width": 1.5 }, a);
      const n = rec.n_links;
      const r = n > 60 ? 0 : 3;
      for (let j = 0; j <= n; j++) if (r) svg("circle", { r: j === n ? 4 : r, fill: j === n ? ink : "#fff" }, joints);
      const disksOf = (rec.scenario || run.scenario);
      return { rec, done, goal, body, links, joints, disks: (disksOf.landmarks || []).concat([disksOf.target]) };
    });
    S.frame = Math.round(S.u * (run.frames - 1));
    const slider = $("slider");
    slider.max = run.frames - 1;
    slider.value = S.frame;
    drawTicks(run);
    setStatus(run.status, run.message);
    $("scale").textContent = run.time_scale.describe + " (the slider's scale, as in --animate)" +
      (run.switch_times.length ? "; blue lines: switches" : "");
    $("warnings").textContent = (run.warnings || []).map((w) => "warning: " + w).join(" ");
    drawPlots();
    setFrame(S.frame);
  }

  function drawTicks(run) {
    // the slider's time scale under it: ticks in simulated time (warped), switches in blue
    const t = $("ticks"), w = $("slider").getBoundingClientRect().width || 400, thumb = 8;
    t.replaceChildren();
    t.setAttribute("viewBox", `0 0 ${w} 16`);
    const x = (u) => thumb + u * (w - 2 * thumb);
    for (const u of run.switch_u) svg("line", { x1: x(u), x2: x(u), y1: 0, y2: 5, stroke: COLORS.landmark }, t);
    let last = -1e9;
    const ticks = run.time_scale.ticks;
    ticks.forEach(([u, label], i) => {
      svg("line", { x1: x(u), x2: x(u), y1: 0, y2: 4, stroke: "#999" }, t);
      // the end's label wins; it is right-aligned, so it needs more room on its left
      const room = i === ticks.length - 1 || x(ticks[i + 1][0]) - x(u) > (i === ticks.length - 2 ? 48 : 30);
      if (x(u) - last < 30 || !room && i > 0) return;
      last = x(u);
      svg("text", { x: x(u), y: 14, "text-anchor": u > 0.97 ? "end" : u < 0.02 ? "start" : "middle" }, t).textContent = label;
    });
  }

  function setFrame(k) {
    const run = S.run;
    if (!run) return;
    k = Math.max(0, Math.min(run.frames - 1, k | 0));
    S.frame = k;
    if (!S.playing) S.u = run.frames > 1 ? k / (run.frames - 1) : 1;
    const labels = [];
    for (const d of S.drawn) {
      const flat = d.rec.joint_positions[k];
      d.links.setAttribute("points", pts(flat, 0, flat.length));
      if (d.body) d.body.setAttribute("points", d.links.getAttribute("points"));
      const joints = d.joints.children;
      for (let i = 0; i < joints.length; i++) {
        joints[i].setAttribute("cx", sx(flat[2 * i])); joints[i].setAttribute("cy", sy(flat[2 * i + 1]));
      }
      d.done.setAttribute("points", eePoints(d.rec, k));
      const p = d.rec.mode[k];
      const sd = d.disks[Math.min(p, d.rec.n_landmarks + 1) - 1];
      d.goal.setAttribute("cx", sx(sd.center[0])); d.goal.setAttribute("cy", sy(sd.center[1]));
      d.goal.setAttribute("r", Math.max(sd.radius * S.view.k * 1.6, 12));
      labels.push(modeLabel(d.rec, p, run.t[k]));
    }
    if (run.obstacle_centers && S.obstacleAt) {
      run.obstacle_centers[k].forEach(([x, y], i) => { if (S.obstacleAt[i]) S.obstacleAt[i](x, y); });
    }
    const slider = $("slider");
    if (+slider.value !== k) slider.value = k;
    $("clock").textContent = `t = ${run.t[k].toFixed(3).padStart(9)}   ` +
      (run.arms ? labels.map((l, a) => `arm ${a + 1}: ${l}`).join("; ") : labels[0]);
    for (const c of document.querySelectorAll(".cursor")) {
      const x = plotX(run.u[k]);
      c.setAttribute("x1", x); c.setAttribute("x2", x);
    }
  }

  function modeLabel(rec, p, t) {
    const stalled = rec.stall_t !== null && t >= rec.stall_t;
    if (p <= rec.n_landmarks) return `mode ${p}: heading to LM${p}` + (stalled ? " (stalled)" : "");
    const inside = rec.time_to_target !== null && t >= rec.time_to_target;
    return `mode ${p}: heading to target` + (inside ? " (inside its disk)" : stalled ? " (stalled)" : "");
  }

  // -- the linked plots ---------------------------------------------------------------------
  const PW = 240, PH = 140, PL = 42, PR = 6, PT = 26, PB = 20;   // PT: the title above the top tick, apart
  const plotX = (u) => PL + u * (PW - PL - PR);
  function drawPlots() {
    const run = S.run, box = $("plots");
    box.replaceChildren();
    // [title, log scale, id, [[values, colour]...], the run's own minimum to pass through and mark]
    const plots = [];
    const arms = run.arms || [];
    const each = (key) => arms.map((rec, a) => [rec[key], armColor(a)]);
    if (run.arms) {
      plots.push(["L and every L_a (log)", true, "plot-lyapunov", [[run.lyapunov, "#333"]].concat(each("lyapunov")), null]);
      plots.push(["min_k S_k of each arm", false, "plot-margin", each("margin"), null]);
      plots.push(["arm-to-arm clearance", false, "plot-arm-clearance", [[run.arm_clearance, "#333"]], run.arm_clearance_min]);
      if (arms.some((rec) => rec.clearance)) plots.push(["clearance", false, "plot-clearance", each("clearance"), null]);
    } else {
      plots.push(["L_p (log)", true, "plot-lyapunov", [[run.lyapunov, "#333"]], null]);
      plots.push(["min_k S_k", false, "plot-margin", [[run.margin, "#333"]], null]);
      // the clearance plot passes through the run's own minimum (a close pass between frames)
      if (run.clearance) plots.push(["clearance", false, "plot-clearance", [[run.clearance, "#333"]], run.clearance_min]);
    }
    for (const [title, log, id, lines, mark] of plots) {
      const p = svg("svg", { viewBox: `0 0 ${PW} ${PH}`, id, "data-testid": id }, box);
      const series = lines.map(([v, color]) => [v.map((x) => (x === null ? NaN : x)), color]);
      const vals = series.flatMap(([v]) => v);
      const pos = vals.filter((v) => v > 0);
      const tiny = pos.length ? Math.min(...pos) : 1;
      const f = log ? (v) => Math.log10(Math.max(v, tiny)) : (v) => v;
      const ys = vals.concat(mark ? [mark.value] : []).map(f).filter(Number.isFinite);
      let lo = Math.min(...ys), hi = Math.max(...ys);
      if (!(hi > lo)) { lo -= 1; hi += 1; }
      const py = (v) => PT + (1 - (f(v) - lo) / (hi - lo)) * (PH - PT - PB);
      svg("text", { x: PL, y: 11, fill: "#333" }, p).textContent = title;
      for (const [v, y] of [[hi, PT], [lo, PH - PB]]) {
        svg("text", { x: PL - 3, y: y + 4, "text-anchor": "end", fill: "#777" }, p).textContent =
          log ? (10 ** v).toExponential(1) : Number(v.toPrecision(3)).toString();
      }
      svg("rect", { x: PL, y: PT, width: PW - PL - PR, height: PH - PT - PB, fill: "none", stroke: "#ddd" }, p);
      for (const [u, label] of run.time_scale.ticks) {
        svg("line", { x1: plotX(u), x2: plotX(u), y1: PH - PB, y2: PH - PB + 3, stroke: "#999" }, p);
        // the ends' labels inside the plot's width: clear of the y ticks' labels at the left
        svg("text", { x: plotX(u), y: PH - 6, "text-anchor": u > 0.97 ? "end" : u < 0.03 ? "start" : "middle",
                      fill: "#777" }, p)
          .textContent = label;
      }
      if (run.time_scale.t_linear !== null) {
        svg("rect", { x: PL, y: PT, width: plotX(run.time_scale.share) - PL, height: PH - PT - PB,
                      fill: "#f3f3f3" }, p);
      }
      for (const u of run.switch_u) {
        svg("line", { x1: plotX(u), x2: plotX(u), y1: PT, y2: PH - PB, stroke: COLORS.landmark, "stroke-opacity": 0.6 }, p);
      }
      for (const [v, color] of series) {
        let d = "";
        const line = v.map((x, k) => [run.u[k], x]);
        if (mark) { line.push([mark.u, mark.value]); line.sort((a, b) => a[0] - b[0]); }
        line.forEach(([u, x]) => { if (Number.isFinite(f(x))) d += `${d ? "L" : "M"}${plotX(u).toFixed(1)},${py(x).toFixed(1)}`; });
        svg("path", { d, fill: "none", stroke: color, "stroke-width": 1.2 }, p);
      }
      if (mark) {
        const dot = svg("circle", { cx: plotX(mark.u), cy: py(mark.value), r: 3, fill: COLORS.goal,
                                    "data-testid": "clearance-min" }, p);
        svg("title", {}, dot).textContent = `min clearance ${Number(mark.value.toPrecision(4))} at t = ${Number(mark.t.toPrecision(4))}`;
        svg("text", { x: PW - PR, y: 11, "text-anchor": "end", fill: COLORS.goal }, p).textContent =
          `min ${Number(mark.value.toPrecision(3))}`;
      }
      svg("line", { class: "cursor", y1: PT, y2: PH - PB, stroke: COLORS.goal, "stroke-width": 1.5 }, p);
      const seek = (ev) => {
        const r = p.getBoundingClientRect();
        const u = ((ev.clientX - r.left) / r.width * PW - PL) / (PW - PL - PR);
        pause();
        setFrame(Math.round(Math.max(0, Math.min(1, u)) * (run.frames - 1)));
      };
      p.addEventListener("pointerdown", (ev) => { p.setPointerCapture(ev.pointerId); seek(ev); });
      p.addEventListener("pointermove", (ev) => { if (ev.buttons) seek(ev); });
    }
  }

  // -- playback -----------------------------------------------------------------------------
  function play() {
    if (!S.run) return;
    if (S.frame >= S.run.frames - 1) { S.u = 0; setFrame(0); }
    S.playing = true; S.last = performance.now();
    $("play").innerHTML = "&#10073;&#10073; pause";
    requestAnimationFrame(tick);
  }
  function pause() {
    S.playing = false;
    $("play").innerHTML = "&#9654; play";
  }
  function tick(now) {
    if (!S.playing || !S.run) return;
    S.u = Math.min(1, S.u + (now - S.last) / 1000 / S.run.duration);
    S.last = now;
    setFrame(Math.round(S.u * (S.run.frames - 1)));
    if (S.u >= 1) pause(); else requestAnimationFrame(tick);
  }

  function setStatus(status, message) {
    const st = $("status");
    st.textContent = status;
    st.className = "status " + status;
    $("message").textContent = message || "";
  }

  // -- editing ------------------------------------------------------------------------------
  function getPath(path) {
    let o = S.scenario;
    for (const part of path.split(".")) {
      const m = /^(\w+)\[(\d+)\]$/.exec(part);
      o = o == null ? undefined : m ? (o[m[1]] || [])[+m[2]] : o[part];
    }
    return o;
  }
  function setPath(path, value) {
    const parts = path.split(".");
    const key = parts.pop();
    // an optional table the scenario has not got yet ([workspace]) comes with its first key, and
    // goes with its last
    if (parts.length === 1 && !/\[/.test(parts[0]) && S.scenario[parts[0]] === undefined) {
      if (value === undefined) return;
      S.scenario[parts[0]] = {};
    }
    const obj = getPath(parts.join("."));
    if (value === undefined) delete obj[key]; else obj[key] = value;
    if (parts.length === 1 && value === undefined && !Object.keys(obj).length && OPTIONAL_TABLES.includes(parts[0])) {
      delete S.scenario[parts[0]];
    }
  }

  function draggable(node, obj, label, key = "center") {
    if (!EDIT) return;
    node.addEventListener("pointerdown", (ev) => {
      ev.preventDefault();
      node.setPointerCapture(ev.pointerId);
      S.dragging = { node, from: toWorld(ev), start: JSON.parse(JSON.stringify(obj[key])), moved: false };
      pause();
    });
    node.addEventListener("pointermove", (ev) => {
      const dr = S.dragging;
      if (!dr || dr.node !== node) return;
      const p = toWorld(ev), dx = p[0] - dr.from[0], dy = p[1] - dr.from[1];
      // a centre or a base is one [x, y]; a polygon's vertices and a wall's ends move together
      const shift = (v) => (Array.isArray(v[0]) ? v.map(shift) : [round3(v[0] + dx), round3(v[1] + dy)]);
      obj[key] = shift(dr.start);
      dr.moved = true;
      updateScene();
      if (S.live) { S.edited = { handle: node, label, key }; schedule(60); }
    });
    const end = () => {
      const dr = S.dragging;
      if (!dr || dr.node !== node) return;
      S.dragging = null;
      if (dr.moved) { S.edited = { handle: node, label, key }; rerun(); }
    };
    node.addEventListener("pointerup", end);
    node.addEventListener("pointercancel", end);
  }

  function parseValue(spec, text) {
    text = text.trim();
    if (text === "") return undefined;                 // an optional key left empty: not set
    if (spec.kind === "text" || spec.kind === "choice") return text;
    // the server names field and value; a number JSON cannot carry (1e400 parses to Infinity,
    // which JSON sends as null) goes as the text typed, so that the message quotes it
    const finite = (v) => typeof v === "number" ? Number.isFinite(v) : Array.isArray(v) ? v.every(finite) : true;
    try { const v = JSON.parse(text); return finite(v) ? v : text; } catch (e) { return text; }
  }

  function fieldRow(spec, path) {
    const id = "f-" + path.replace(/[^\w]+/g, "-");
    let input;
    if (spec.kind === "choice") {
      input = html("select", { id });
      for (const c of spec.choices) input.append(html("option", { value: c, text: c }));
    } else if (spec.kind === "bool") {
      input = html("input", { id, type: "checkbox" });
    } else {
      input = html("input", { id, type: "text", spellcheck: "false",
                              placeholder: spec.required ? "" : spec.default == null ? "not set" : fmt(spec.default) });
    }
    input.dataset.field = path;
    input.dataset.testid = "field-" + path;
    const err = html("span", { class: "error", "data-testid": "error-" + path });
    const commit = () => {
      // Enter or leaving the field commits what typing would have after its pause: that pause's
      // commit is dropped, else it re-runs later, after (say) the form was rebuilt, and its refusal
      // lands on this field's line, now off the page, and wipes the newer edit's message
      clearTimeout(input._t);
      const v = spec.kind === "bool" ? input.checked : parseValue(spec, input.value);
      setPath(path, v);
      S.edited = { input, err, label: path };
      if (/center$|base$|radius$|safety$|polygon$|segment$|bounds$/.test(path)) updateScene();
      rerun();
    };
    input.addEventListener("change", commit);
    if (input.type === "text") input.addEventListener("input", () => { clearTimeout(input._t); input._t = setTimeout(commit, 600); });
    S.inputs.set(path, input);
    return html("div", { class: "row" }, html("label", { for: id, text: spec.key }), input, err);
  }

  function buildEditor() {
    if (!EDIT) return;
    const ed = $("editor"), sc = S.scenario, sch = S.schema;
    ed.replaceChildren();
    S.inputs = new Map();
    // a list of disks with their fields, remove and add buttons; in a scenario of several arms
    // arm a's landmarks and target are under arms[a]. and their test ids start arm-a-
    const items = (name, list, title, canRemove, onAdd, { parent = ed, where = "", tag = "" } = {}) => {
      const fs = html("fieldset", {}, html("legend", { text: title }));
      const one = name === "landmarks" ? "landmark" : "obstacle", errId = `${tag}error-${name}`;
      list.forEach((item, i) => {
        const path = name === "target" ? where + "target" : `${where}${name}[${i}]`;
        // an obstacle that is a polygon or a wall has that kind's keys (armnav.viewer.form)
        const kind = name === "obstacles" ? { polygon: "polygons", segment: "walls" }[shapeKey(item)] : null;
        const specs = (kind && sch.items[kind]) || sch.items[name];
        const what = kind ? ` (${kind === "walls" ? "wall" : "polygon"})` : "";
        const head = html("div", { class: "item-head" }, html("span", { text: name === "target" ? "target" : `${one} ${i + 1}${what}` }));
        if (canRemove) {
          head.append(html("button", { type: "button", class: "small", "data-testid": `${tag}remove-${one}-${i + 1}`,
                                       text: "remove", onclick: () => { list.splice(i, 1); S.edited = { label: path, errId }; refresh(); } }));
        }
        const box = html("div", { class: "item" }, head);
        for (const spec of specs) box.append(fieldRow(spec, `${path}.${spec.key}`));
        fs.append(box);
      });
      const fsErr = html("div", { class: "error", "data-testid": errId });
      const add = (testid, text, kind) => html("button", { type: "button", "data-testid": testid, text,
        onclick: () => { onAdd(kind); S.edited = { label: where + name, errId }; refresh(); } });
      if (onAdd) fs.append(html("div", { class: "buttons" },
        add(`${tag}add-${one}`, `add ${name === "landmarks" ? "a landmark" : "an obstacle"}`, "disk"),
        name === "obstacles" ? add("add-polygon", "add a polygon", "polygon") : null,
        name === "obstacles" ? add("add-wall", "add a wall", "segment") : null));
      fs.append(fsErr);
      parent.append(fs);
    };
    const tables = (list) => {
      for (const [name, specs] of list) {
        const fs = html("fieldset", {}, html("legend", { text: `[${name}]` }));
        for (const spec of specs) fs.append(fieldRow(spec, `${name}.${spec.key}`));
        ed.append(fs);
      }
    };
    sc.obstacles = sc.obstacles || [];
    if (many()) {   // several arms: each arm's keys, landmarks and target; the shared tables and obstacles
      ed.append(html("p", { class: "note", "data-testid": "arms-note",
                            text: `${sc.arms.length} arm${sc.arms.length > 1 ? "s" : ""} ([[arms]]): drag or edit any arm's ` +
                                  "landmarks, target or base; add or remove arms and their landmarks." }));
      sc.arms.forEach((arm, a) => {
        const tag = `arm-${a + 1}-`, where = `arms[${a}].`;
        const head = html("legend", { text: `arm ${a + 1} ` });
        const fs = html("fieldset", { "data-testid": `arm-${a + 1}-fields` }, head);
        if (sc.arms.length > 1) {   // one arm stays: an [[arms]] file of one table still loads
          head.append(html("button", { type: "button", class: "small", "data-testid": `remove-arm-${a + 1}`, text: "remove",
                                       onclick: () => { sc.arms.splice(a, 1); S.edited = { label: "arms", errId: "error-arms" }; refresh(); } }));
        }
        for (const spec of sch.arms.arm) fs.append(fieldRow(spec, `${where}${spec.key}`));
        arm.landmarks = arm.landmarks || [];
        items("landmarks", arm.landmarks, "landmarks (in visiting order)", true, () => addLandmark(a), { parent: fs, where, tag });
        items("target", [arm.target], "target", false, null, { parent: fs, where, tag });
        ed.append(fs);
      });
      armsFieldset(ed);
      items("obstacles", sc.obstacles, "Obstacles", true, addObstacle);
      tables([["control", sch.arms.control], ["simulation", sch.tables.simulation]]
        .concat(sch.tables.workspace ? [["workspace", sch.tables.workspace]] : []));
    } else {
      sc.landmarks = sc.landmarks || [];
      items("landmarks", sc.landmarks, "Landmarks (in visiting order)", true, () => addLandmark(0));
      items("target", [sc.target], "Target", false, null);
      items("obstacles", sc.obstacles, "Obstacles", true, addObstacle);
      tables(Object.entries(sch.tables));
      armsFieldset(ed);
    }
    fileFieldset(ed);
    updateScene();
  }

  function armsFieldset(ed) {   // "add an arm" and the error line of adding or removing an arm
    const err = html("div", { class: "error", "data-testid": "error-arms" });
    ed.append(html("fieldset", {}, html("legend", { text: "Arms" }),
      many() ? null : html("p", { class: "note", text: "another arm makes this a scenario of several arms ([[arms]])" }),
      html("div", { class: "buttons" },
        html("button", { type: "button", "data-testid": "add-arm", text: "add an arm", onclick: addArm })),
      err));
  }

  function fileFieldset(ed) {   // download or load the scenario, and re-run while dragging
    const fileErr = html("div", { class: "error", "data-testid": "error-file" });
    const file = html("input", { type: "file", accept: ".toml,text/plain", hidden: "", "data-testid": "load-file" });
    file.addEventListener("change", () => loadFile(file, fileErr));
    const live = html("input", { type: "checkbox", id: "live", "data-testid": "live" });
    live.checked = S.live;
    live.addEventListener("change", () => { S.live = live.checked; });
    ed.append(html("fieldset", {}, html("legend", { text: "Scenario file" }),
      html("div", { class: "buttons" },
        html("button", { type: "button", "data-testid": "download", text: "download TOML", onclick: () => download(fileErr) }),
        html("button", { type: "button", "data-testid": "load", text: "load TOML\u2026", onclick: () => file.click() }), file),
      html("div", { class: "row" }, html("label", { for: "live", text: "re-run while dragging" }), live),
      fileErr));
  }

  function refresh() {
    buildEditor();
    drawScene();
    rerun();
  }

  // arm a's record in the run on screen, unless arms came or went since (its start would be another's)
  function recordOf(a) {
    const recs = S.run ? records(S.run) : [];
    return recs.length === scenes().length && !!S.run.arms === many() ? recs[a] : null;
  }
  function addLandmark(a) {
    // halfway between arm a's last landmark (or the start of the run) and its target
    const one = scenes()[a], lms = one.landmarks, rec = recordOf(a);
    const from = lms.length ? lms[lms.length - 1].center : rec ? rec.end_effector[0] : one.arm.base;
    const to = one.target.center;
    const like = lms.length ? lms[lms.length - 1] : one.target;
    lms.push({ center: [round3((from[0] + to[0]) / 2), round3((from[1] + to[1]) / 2)], radius: like.radius, eta: like.eta });
  }
  function addObstacle(kind = "disk") {
    // in some arm's reach (and inside the workspace box), as far as possible from every arm at the
    // start, every disk's centre and every obstacle; a disk, or a square polygon or a wall of its size
    const sc = S.scenario, avoid = [], box = boxOf(sc);
    scenes().forEach((one, a) => {
      const rec = recordOf(a);
      if (rec) { const f = rec.joint_positions[0]; for (let i = 0; i < f.length; i += 2) avoid.push([f[i], f[i + 1]]); }
      else avoid.push(one.arm.base);
    });
    for (const d of disks()) avoid.push(d.center);
    for (const o of sc.obstacles) { const v = shapeOf(o); if (v) avoid.push(...v); else if (finitePoint(o.center)) avoid.push(o.center); }
    let best = null, bestD = -1, bestL = 0;
    for (const one of scenes()) {
      const L = sum(one.arm.lengths), b = one.arm.base;
      for (let r = 0.3; r <= 0.8; r += 0.1) for (let a = 0; a < 2 * Math.PI; a += Math.PI / 12) {
        const p = [b[0] + r * L * Math.cos(a), b[1] + r * L * Math.sin(a)];
        if (box && !(p[0] > box[0][0] && p[0] < box[0][1] && p[1] > box[1][0] && p[1] < box[1][1])) continue;
        const dmin = Math.min(...avoid.map((q) => Math.hypot(p[0] - q[0], p[1] - q[1])));
        if (dmin > bestD) { bestD = dmin; best = p; bestL = L; }
      }
    }
    if (!best) { best = scenes()[0].arm.base; bestD = 0; bestL = sum(scenes()[0].arm.lengths); }   // no room: the server says so
    const s = round3(Math.min(0.05 * bestL, bestD / 3)), [x, y] = [round3(best[0]), round3(best[1])];
    if (kind === "polygon") sc.obstacles.push({ polygon: [[x - s, y - s], [x + s, y - s], [x + s, y + s], [x - s, y + s]].map((v) => v.map(round3)) });
    else if (kind === "segment") sc.obstacles.push({ segment: [[x - s, y], [x + s, y]].map((v) => v.map(round3)) });
    else sc.obstacles.push({ center: [x, y], radius: s });
  }
  async function addArm() {
    // the server places the copy of the last arm (armnav.viewer.add_arm): where it starts clear of
    // the others is the loader's verdict, not a second copy of its geometry here
    S.edited = { label: "arms", errId: "error-arms" };
    let resp, data;
    try { [resp, data] = await post("api/add-arm", { scenario: S.scenario }); }
    catch (e) { data = { error: `the server did not answer: ${e.message}` }; }
    if (!resp || !resp.ok) { showError(S.edited, data.error || "error"); return; }
    S.scenario = data.scenario;
    computeView();
    refresh();
  }

  // -- talking to the server -----------------------------------------------------------------
  async function post(path, body, signal) {
    const resp = await fetch(path, { method: "POST", headers: { "content-type": "application/json" },
                                     body: JSON.stringify(body), signal });
    let data;
    try { data = await resp.json(); } catch (e) { data = { error: `${resp.status} ${resp.statusText}` }; }
    return [resp, data];
  }

  function schedule(ms) { clearTimeout(S.timer); S.timer = setTimeout(rerun, ms); }

  async function rerun() {
    clearTimeout(S.timer);
    if (!EDIT) return;
    if (S.inflight) S.inflight.abort();                 // a newer edit supersedes the older request
    const ctl = new AbortController(), seq = ++S.seq, edited = S.edited;
    S.inflight = ctl;
    setRunning(true);
    let resp, data;
    try {
      [resp, data] = await post("api/simulate", { scenario: S.scenario }, ctl.signal);
    } catch (e) {
      if (e.name === "AbortError") return;
      data = { error: `the server did not answer: ${e.message}` };
    }
    if (seq !== S.seq) return;
    S.inflight = null;
    setRunning(false);
    if (resp && resp.ok) {
      S.run = data;
      S.runs += 1;
      clearErrors();
      if (!S.dragging) { computeView(); drawScene(); } else drawRun();
      document.body.dataset.runs = String(S.runs);
    } else {
      showError(edited, data.error || "error");       // the last good run stays on screen
    }
    document.body.dataset.done = String(seq);
    const w = S.waiters; S.waiters = [];
    for (const f of w) f(resp && resp.ok);
  }

  function setRunning(on) {
    $("running").hidden = !on;
    document.body.dataset.state = on ? "running" : "idle";
  }

  function clearErrors() {
    for (const e of document.querySelectorAll("#editor .error")) e.textContent = "";
    for (const e of document.querySelectorAll(".invalid")) e.classList.remove("invalid");
    $("drag-error").hidden = true;
    $("drag-error").textContent = "";
  }

  function showError(edited, message) {
    clearErrors();
    if (edited && edited.handle) {
      // beside the handle that was dragged
      edited.handle.classList.add("invalid");
      const box = $("drag-error"), ws = $("workspace"), hb = edited.handle.getBoundingClientRect(),
            cb = ws.parentNode.getBoundingClientRect();
      box.textContent = message;
      box.hidden = false;
      box.style.left = Math.min(hb.right - cb.left + 6, cb.width - 260) + "px";
      box.style.top = Math.max(0, hb.top - cb.top - 4) + "px";
      const row = S.inputs.get(`${edited.label}.${edited.key}`);
      if (row) row.classList.add("invalid");
    } else if (edited && errorLine(edited)) {
      errorLine(edited).textContent = message;
      if (edited.input) edited.input.classList.add("invalid");
    } else {
      const box = $("drag-error");
      box.textContent = message; box.hidden = false; box.style.left = "8px"; box.style.top = "8px";
    }
  }

  // the line for an edit's error: a form field's own, or one named by its test id, looked up when
  // the error comes (adding or removing things rebuilds the form, and a line kept from before is gone)
  function errorLine(edited) {
    if (edited.err) return edited.err;
    return edited.errId ? document.querySelector(`[data-testid="${edited.errId}"]`) : null;
  }

  async function download(err) {
    const [resp, data] = await post("api/toml", { scenario: S.scenario });
    if (!resp.ok) { err.textContent = data.error; return; }
    err.textContent = "";
    const a = html("a", { href: URL.createObjectURL(new Blob([data.toml], { type: "application/toml" })),
                          download: "scenario.toml" });
    document.body.append(a); a.click(); a.remove();
  }

  async function loadFile(file, err) {
    const f = file.files[0];
    if (!f) return;
    const text = await f.text();
    file.value = "";
    const [resp, data] = await post("api/load", { toml: text });
    if (!resp.ok) { err.textContent = `${f.name}: ${data.error}`; return; }
    err.textContent = "";
    S.scenario = data.scenario;
    S.edited = { label: "file", errId: "error-file" };
    computeView();
    refresh();
  }

  // -- start ----------------------------------------------------------------------------------
  function wire() {
    $("play").addEventListener("click", () => (S.playing ? pause() : play()));
    $("slider").addEventListener("input", () => { pause(); setFrame(+$("slider").value); });
    window.addEventListener("resize", () => { if (S.run) drawTicks(S.run); });
    document.addEventListener("keydown", (ev) => {   // space: play/pause, unless typing
      if (ev.key !== " " || /^(INPUT|SELECT|TEXTAREA|BUTTON)$/.test(ev.target.tagName)) return;
      ev.preventDefault();
      if (S.playing) pause(); else play();
    });
    window.armnav = {
      get scenario() { return S.scenario; },
      get run() { return S.run; },
      seek(u) { pause(); setFrame(Math.round(u * (S.run.frames - 1))); },
      // re-run now; resolves (true when the run was good) once the page has redrawn
      rerun() { return new Promise((res) => { S.waiters.push(res); rerun(); }); },
      setScenario(sc) { S.scenario = sc; computeView(); buildEditor(); drawScene(); return this.rerun(); },
    };
  }

  async function start() {
    wire();
    if (EDIT) {
      const [sc, sch] = await Promise.all([fetch("api/scenario").then((r) => r.json()),
                                           fetch("api/schema").then((r) => r.json())]);
      S.scenario = sc; S.schema = sch;
      computeView(); buildEditor(); drawScene();
      rerun();
    } else {
      S.run = boot.run; S.scenario = boot.run.scenario;
      S.runs = 1;
      computeView(); drawScene();
      document.body.dataset.runs = "1";
    }
  }
  start();
})();
