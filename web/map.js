// The SVG map: site frame in metres (y up), zoom and pan with mouse, wheel or fingers, taps reported
// in site coordinates. Drawing only: the state lives in app.js.

const SVG = "http://www.w3.org/2000/svg";
const TRACE_COLOURS = ["#2c6e49", "#8e3b96", "#1f5fa8", "#b26a00", "#b3261e", "#00838f"];

function el(name, attrs = {}, parent = null) {
  const node = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  if (parent) parent.appendChild(node);
  return node;
}

const pointsAttr = (pts) => pts.map(([x, y]) => `${x.toFixed(3)},${y.toFixed(3)}`).join(" ");

export function colourOf(index) {
  return TRACE_COLOURS[index % TRACE_COLOURS.length];
}

// Site-frame position of turret `i` for a pose.
export function turretAt(agv, pose, i) {
  const [tx, ty] = agv.turret_positions[i];
  const c = Math.cos(pose.a), s = Math.sin(pose.a);
  return [pose.x + c * tx - s * ty, pose.y + s * tx + c * ty];
}

export class SiteMap {
  constructor(svg, { onTap }) {
    this.svg = svg;
    this.world = svg.querySelector("#world");
    this.onTap = onTap;
    this.view = { tx: 0, ty: 0, s: 10 };
    this.agvs = new Map();
    this.showTraces = true;
    this.showWheels = false;
    this.pointers = new Map();
    this.bindGestures();
    new ResizeObserver(() => this.fitted && this.fit()).observe(svg);
  }

  setSite(site) {
    this.site = site;
    this.world.replaceChildren();
    this.agvs.clear();
    // An offroad site (pianos) has a room and no zones.
    const all = site.zones.flatMap((z) => z.polygon).concat(site.offroad ? site.offroad.room : []);
    const xs = all.map((p) => p[0]), ys = all.map((p) => p[1]);
    this.bounds = { x0: Math.min(...xs), x1: Math.max(...xs), y0: Math.min(...ys), y1: Math.max(...ys) };
    this.drawGrid();
    const layer = (cls) => el("g", { class: cls }, this.world);
    const zones = layer("zones");
    for (const zone of site.zones) {
      el("polygon", { class: "zone", points: pointsAttr(zone.polygon), "data-zone": zone.name }, zones);
      const [cx, cy] = centroid(zone.polygon);
      this.label(zones, cx, cy, zone.name, "zone-label");
    }
    const obstacles = layer("obstacles");
    for (const r of site.obstacles || []) el("polygon", { class: "obstacle", points: pointsAttr(r.polygon) }, obstacles);
    const translation = layer("translation");
    for (const r of site.translation_only || []) el("polygon", { class: "translation-only", points: pointsAttr(r.polygon) }, translation);
    this.planLayer = layer("plans");
    this.traceLayer = layer("traces");
    this.wheelLayer = layer("wheel-traces");
    this.goalLayer = layer("goals");
    this.agvLayer = layer("agvs");
    this.pickLayer = layer("picks");
    site.agvs.forEach((agv, index) => this.addAgv(agv, index));
    this.setWheels(this.showWheels);
    this.fit();
  }

  label(parent, x, y, text, cls) {
    // Text is drawn upright: undo the y flip locally.
    const t = el("text", { class: cls, x, y: -y, transform: "scale(1,-1)", "text-anchor": "middle" }, parent);
    t.textContent = text;
    return t;
  }

  drawGrid() {
    const g = el("g", { class: "grid" }, this.world);
    const step = 10;
    const b = this.bounds;
    const x0 = Math.floor(b.x0 / step) * step - step, x1 = Math.ceil(b.x1 / step) * step + step;
    const y0 = Math.floor(b.y0 / step) * step - step, y1 = Math.ceil(b.y1 / step) * step + step;
    for (let x = x0; x <= x1; x += step) {
      el("line", { x1: x, y1: y0, x2: x, y2: y1 }, g);
      this.label(g, x + 0.3, y0 + 0.5, `${x} m`, "").setAttribute("text-anchor", "start");
    }
    for (let y = y0; y <= y1; y += step) {
      el("line", { x1: x0, y1: y, x2: x1, y2: y }, g);
      this.label(g, x0 + 0.3, y + 0.3, `${y} m`, "").setAttribute("text-anchor", "start");
    }
  }

  addAgv(agv, index) {
    const colour = colourOf(index);
    const trace = el("polyline", { class: "trace", stroke: colour }, this.traceLayer);
    // A coverage plan answered by lemon-service (the `plan` field), drawn once per plan id.
    const plan = el("polyline", { class: "plan-path", stroke: colour, "data-host": agv.host }, this.planLayer);
    const wheels = [0, 1, 2].map(() => el("polyline", { class: "wheel-trace", stroke: colour }, this.wheelLayer));
    const goal = el("g", { class: "goal-marker", "data-host": agv.host }, this.goalLayer);
    const goalLine = el("line", { class: "goal-line", stroke: colour }, goal);
    const goalMark = el("circle", { class: "goal", r: 0.6, stroke: colour }, goal);
    const g = el("g", { class: "agv", "data-host": agv.host }, this.agvLayer);
    const body = el("g", {}, g);
    el("polygon", { class: "outline", points: pointsAttr(agv.outline), fill: colour, "fill-opacity": 0.35 }, body);
    el("line", { class: "heading", x1: 0, y1: 0, x2: agv.outline_radius, y2: 0 }, body);
    const vectors = [0, 1, 2].map((i) => {
      const [tx, ty] = agv.turret_positions[i];
      el("circle", { cx: tx, cy: ty, r: 0.12, fill: "#1d231f" }, body);
      return {
        measured: el("line", { class: "vec-measured", x1: tx, y1: ty, x2: tx, y2: ty }, body),
        ordered: el("line", { class: "vec-ordered", x1: tx, y1: ty, x2: tx, y2: ty }, body),
      };
    });
    const label = this.label(g, 0, 0, `${agv.host}`, "agv-label");
    this.agvs.set(agv.host, { agv, colour, trace, plan, planId: null, wheels, goal, goalLine, goalMark, g, body, vectors, label, points: [] });
  }

  // Replace a tree's trace with history points [t, x, y, a, ...].
  setTrace(host, points) {
    const item = this.agvs.get(host);
    if (!item) return;
    item.points = points.map((p) => ({ x: p[1], y: p[2], a: p[3] }));
    this.redrawTrace(item);
  }

  addTracePoint(host, pose) {
    const item = this.agvs.get(host);
    if (!item) return;
    item.points.push(pose);
    if (item.points.length > 200000) item.points.splice(0, item.points.length - 200000);
    this.redrawTrace(item);
  }

  redrawTrace(item) {
    item.trace.setAttribute("points", pointsAttr(item.points.map((p) => [p.x, p.y])));
    if (this.showWheels) {
      item.wheels.forEach((line, i) =>
        line.setAttribute("points", pointsAttr(item.points.map((p) => turretAt(item.agv, p, i)))));
    }
  }

  setTraces(on) {
    this.showTraces = on;
    this.traceLayer.style.display = on ? "" : "none";
  }

  setWheels(on) {
    this.showWheels = on;
    this.wheelLayer.style.display = on ? "" : "none";
    if (on) for (const item of this.agvs.values()) this.redrawTrace(item);
  }

  // Draw one tree's live state.
  update(host, s, { stale, selected }) {
    const item = this.agvs.get(host);
    if (!item) return;
    const deg = (s.a * 180) / Math.PI;
    item.body.setAttribute("transform", `translate(${s.x} ${s.y}) rotate(${deg})`);
    item.label.setAttribute("x", s.x);
    item.label.setAttribute("y", -s.y - item.agv.outline_radius - 0.4);
    item.g.dataset.x = s.x;
    item.g.dataset.y = s.y;
    item.g.dataset.a = s.a;
    item.g.classList.toggle("stale", !!stale);
    item.g.classList.toggle("selected", !!selected);
    // Turret vectors in the platform frame: direction = turret orientation, length = traction speed
    // (full wheel limit = 2 m; a short stub when still so the orientation shows).
    const wheel = item.agv.limits.wheel || 1;
    item.vectors.forEach((v, i) => {
      const [tx, ty] = item.agv.turret_positions[i];
      const set = (line, angle, speed) => {
        const len = 0.35 + (1.65 * Math.min(Math.abs(speed), wheel)) / wheel;
        const sign = speed < 0 ? -1 : 1;
        line.setAttribute("x2", tx + sign * len * Math.cos(angle));
        line.setAttribute("y2", ty + sign * len * Math.sin(angle));
      };
      set(v.measured, s.tm[i], s.vm[i]);
      set(v.ordered, s.tc[i], s.vc[i]);
    });
    const plan = s.plan && s.plan.status === "done" && Array.isArray(s.plan.path) ? s.plan : null;
    const planId = plan ? plan.id : null;
    if (planId !== item.planId) {
      item.planId = planId;
      item.plan.setAttribute("points", plan ? pointsAttr(plan.path.map((p) => [p[0], p[1]])) : "");
      item.plan.dataset.samples = plan ? plan.path.length : 0;
    }
    const hasGoal = s.state !== -1;
    item.goal.style.display = hasGoal ? "" : "none";
    if (hasGoal) {
      item.goalMark.setAttribute("cx", s.goal[0]);
      item.goalMark.setAttribute("cy", s.goal[1]);
      item.goalLine.setAttribute("x1", s.x);
      item.goalLine.setAttribute("y1", s.y);
      item.goalLine.setAttribute("x2", s.goal[0]);
      item.goalLine.setAttribute("y2", s.goal[1]);
    }
  }

  showPick(point) {
    this.pickLayer.replaceChildren();
    if (point) el("circle", { class: "pick", cx: point[0], cy: point[1], r: 0.8 }, this.pickLayer);
  }

  // --- view ---
  apply() {
    const { tx, ty, s } = this.view;
    this.world.setAttribute("transform", `translate(${tx} ${ty}) scale(${s} ${-s})`);
    if (this.onView) this.onView(this.view);
  }

  fit() {
    if (!this.bounds) return;
    this.fitted = true;
    const r = this.svg.getBoundingClientRect();
    const b = this.bounds, pad = 3;
    const w = b.x1 - b.x0 + 2 * pad, h = b.y1 - b.y0 + 2 * pad;
    const s = Math.max(0.5, Math.min(r.width / w, r.height / h));
    this.view = { s, tx: r.width / 2 - s * (b.x0 + b.x1) / 2, ty: r.height / 2 + s * (b.y0 + b.y1) / 2 };
    this.apply();
  }

  zoomAt(factor, cx, cy) {
    this.fitted = false;
    const v = this.view;
    const s = Math.min(400, Math.max(0.5, v.s * factor));
    const k = s / v.s;
    this.view = { s, tx: cx - k * (cx - v.tx), ty: cy - k * (cy - v.ty) };
    this.apply();
  }

  zoomCentre(factor) {
    const r = this.svg.getBoundingClientRect();
    this.zoomAt(factor, r.width / 2, r.height / 2);
  }

  // Site point -> viewport (client) coordinates.
  toScreen(x, y) {
    const r = this.svg.getBoundingClientRect();
    return [r.left + this.view.tx + this.view.s * x, r.top + this.view.ty - this.view.s * y];
  }

  // Client coordinates -> site point.
  toSite(clientX, clientY) {
    const r = this.svg.getBoundingClientRect();
    return [(clientX - r.left - this.view.tx) / this.view.s, -(clientY - r.top - this.view.ty) / this.view.s];
  }

  bindGestures() {
    const svg = this.svg;
    svg.addEventListener("pointerdown", (e) => {
      svg.setPointerCapture(e.pointerId);
      this.pointers.set(e.pointerId, { x: e.clientX, y: e.clientY });
      if (this.pointers.size === 1) this.tap = { x: e.clientX, y: e.clientY, t: performance.now(), moved: false };
      else this.tap = null;
    });
    svg.addEventListener("pointermove", (e) => {
      const prev = this.pointers.get(e.pointerId);
      if (!prev) return;
      const cur = { x: e.clientX, y: e.clientY };
      if (this.pointers.size === 1) {
        if (this.tap && Math.hypot(cur.x - this.tap.x, cur.y - this.tap.y) > 8) this.tap.moved = true;
        if (!this.tap || this.tap.moved) {
          this.fitted = false;
          this.view.tx += cur.x - prev.x;
          this.view.ty += cur.y - prev.y;
          this.apply();
        }
      } else if (this.pointers.size === 2) {
        const [other] = [...this.pointers.entries()].filter(([id]) => id !== e.pointerId).map(([, p]) => p);
        const before = Math.hypot(prev.x - other.x, prev.y - other.y);
        const after = Math.hypot(cur.x - other.x, cur.y - other.y);
        const r = svg.getBoundingClientRect();
        if (before > 0) this.zoomAt(after / before, (cur.x + other.x) / 2 - r.left, (cur.y + other.y) / 2 - r.top);
      }
      this.pointers.set(e.pointerId, cur);
    });
    const end = (e) => {
      this.pointers.delete(e.pointerId);
      const tap = this.tap;
      this.tap = null;
      if (e.type === "pointerup" && tap && !tap.moved && performance.now() - tap.t < 800 && this.pointers.size === 0) {
        this.onTap(this.toSite(e.clientX, e.clientY));
      }
    };
    svg.addEventListener("pointerup", end);
    svg.addEventListener("pointercancel", end);
    svg.addEventListener("wheel", (e) => {
      e.preventDefault();
      const r = svg.getBoundingClientRect();
      this.zoomAt(Math.exp(-e.deltaY / 400), e.clientX - r.left, e.clientY - r.top);
    }, { passive: false });
  }
}

function centroid(polygon) {
  const n = polygon.length;
  return [polygon.reduce((s, p) => s + p[0], 0) / n, polygon.reduce((s, p) => s + p[1], 0) / n];
}
