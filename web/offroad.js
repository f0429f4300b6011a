// The offroad part of the dashboard (a site with an [offroad] table: abattoirs-2014): the room walls and
// the forbidden areas, each piano as its outline at its pose coloured by its state, the visitors, the
// potential field of one piano as a heat map (canvas under the SVG map), a legend with the piano
// selector, and the wind. Drawing and the offroad alert conditions only: the state lives in app.js.
// Nothing here runs for a tree site.

const SVG = "http://www.w3.org/2000/svg";
// Stale limit of the room's timestamps (wind.at, visitors.at, orders_at), browser clock, seconds.
export const ROOM_STALE_S = 5;
// Attractive (C > 0: the piano climbs towards it) and repulsive (C < 0) colours of the heat map.
// (The PRGn diverging pair: colour-blind safe, and clear of the red / amber / grey of the piano states.)
export const ATTRACTIVE = [27, 120, 55];
export const REPULSIVE = [118, 42, 131];
const RESTRAINED = new Set(["blocked", "stale_pose"]);

function el(name, attrs = {}, parent = null) {
  const node = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  if (parent) parent.appendChild(node);
  return node;
}

const pointsAttr = (pts) => pts.map(([x, y]) => `${(+x).toFixed(3)},${(+y).toFixed(3)}`).join(" ");
const num = (x) => typeof x === "number" && isFinite(x);
const fmt = (x, d = 2) => (num(x) ? x.toFixed(d) : "–");

// Colour of a field value for a scale of ±m: [r, g, b, a] (null outside the room: transparent).
export function fieldColour(v, m) {
  if (!num(v)) return [0, 0, 0, 0];
  const t = Math.max(-1, Math.min(1, m > 0 ? v / m : 0));
  const [r, g, b] = t >= 0 ? ATTRACTIVE : REPULSIVE;
  const k = Math.abs(t);
  // From a pale neutral at 0 to the full colour at ±m; never fully transparent inside the room.
  const mix = (c) => Math.round(245 + (c - 245) * k);
  return [mix(r), mix(g), mix(b), Math.round(90 + 130 * k)];
}

// State of a piano for its colour: down (grey) > stop (red) > restrained (amber) > ok.
export function pianoState(s) {
  if (!s || !s.is_up) return "down";
  if (s.stop) return "stop";
  if (RESTRAINED.has(s.restraint)) return "restrained";
  return "ok";
}

// Where the wind blows to, degrees counter-clockwise from the site's +x axis.
export function blowingDeg(directionDeg, northDeg) {
  return (((northDeg - directionDeg + 180) % 360) + 360) % 360;
}

// Tracks when a value last changed, on the browser's clock.
class ChangeClock {
  constructor() { this.value = undefined; this.since = 0; }
  see(value, now) {
    if (value !== this.value) { this.value = value; this.since = now; }
    return (now - this.since) / 1000;
  }
}

export class OffroadView {
  constructor(map, wrap, { colourOf, onSelectField }) {
    this.map = map;
    this.wrap = wrap;
    this.colourOf = colourOf;
    this.onSelectField = onSelectField;
    this.pianos = new Map();
    this.fields = {};
    this.fieldsVersion = null;
    this.fieldHost = null;
    this.outlineKey = null;
    this.wind = new ChangeClock();
    this.visitorsAt = new ChangeClock();
    this.orders = new Map();
    this.windStale = false;
    this.room = {};
    new ResizeObserver(() => this.draw()).observe(map.svg);
  }

  // Draws the static part after map.setSite(site) (which empties the map).
  setSite(site) {
    this.site = site;
    const off = site.offroad;
    const world = this.map.world;
    this.pianos.clear();
    const before = (cls, ref) => {
      const g = el("g", { class: cls });
      world.insertBefore(g, ref || null);
      return g;
    };
    const rooms = before("offroad-room", this.map.planLayer);
    el("polygon", { class: "room-walls", points: pointsAttr(off.room) }, rooms);
    const forbidden = before("offroad-forbidden", this.map.planLayer);
    for (const area of off.forbidden || []) {
      el("polygon", { class: "forbidden", points: pointsAttr(area.polygon), "data-name": area.name }, forbidden);
      const c = area.polygon.reduce((s, p) => [s[0] + p[0] / area.polygon.length, s[1] + p[1] / area.polygon.length], [0, 0]);
      this.map.label(forbidden, c[0], c[1], area.name, "forbidden-label");
    }
    this.visitorLayer = before("visitors", this.map.pickLayer);
    this.pianoLayer = before("pianos", this.map.pickLayer);
    off.pianos.forEach((piano, index) => this.addPiano(piano, index));
    this.buildOverlays();
    this.selectField(off.pianos.length ? off.pianos[0].host : null);
  }

  addPiano(piano, index) {
    const colour = this.colourOf(index);
    const g = el("g", { class: "piano", "data-host": piano.host, "data-name": piano.name, "data-state": "down" }, this.pianoLayer);
    const body = el("g", {}, g);
    // A black grand piano ringed with its panel's colour; the state colours override the fill (CSS).
    const outline = el("polygon", { class: "piano-outline", points: pointsAttr(this.site.offroad.outline), stroke: colour }, body);
    el("line", { class: "heading", x1: 0, y1: 0, x2: 1.0, y2: 0 }, body);
    el("circle", { class: "piano-origin", cx: 0, cy: 0, r: 0.12 }, body);
    const label = this.map.label(g, piano.start[0], piano.start[1], piano.name, "piano-label");
    const trace = el("polyline", { class: "trace", stroke: colour, "data-host": piano.host }, this.map.traceLayer);
    const item = { piano, colour, g, body, outline, label, trace, points: [] };
    this.pianos.set(piano.host, item);
    this.place(item, { x: piano.start[0], y: piano.start[1], a: piano.start[2] });
  }

  place(item, { x, y, a }) {
    item.body.setAttribute("transform", `translate(${x} ${y}) rotate(${(a * 180) / Math.PI})`);
    item.label.setAttribute("x", x);
    item.label.setAttribute("y", -y - 2.6);
    Object.assign(item.g.dataset, { x, y, a });
  }

  // Replace a piano's trace with history points [t, x, y, a, ...] (the bridge's decimation).
  setTrace(host, points) {
    const item = this.pianos.get(host);
    if (!item) return;
    item.points = points.map((p) => [p[0], p[1], p[2]]);
    item.trace.setAttribute("points", pointsAttr(item.points.map((p) => [p[1], p[2]])));
  }

  // Same decimation as the bridge: a point per 5 cm moved or 2 s.
  addTracePoint(item, s, time, dash) {
    const last = item.points[item.points.length - 1];
    if (last) {
      const dt = time - last[0];
      const moved = Math.hypot(s.x - last[1], s.y - last[2]);
      if (!(dt >= dash.history_max_interval || (dt >= 0.2 && moved >= dash.history_min_distance))) return;
    }
    item.points.push([time, s.x, s.y]);
    const horizon = time - dash.history_hours * 3600;
    while (item.points.length && item.points[0][0] < horizon) item.points.shift();
    item.trace.setAttribute("points", pointsAttr(item.points.map((p) => [p[1], p[2]])));
  }

  buildOverlays() {
    for (const id of ["heatmap", "wind", "offroad-legend"]) document.getElementById(id)?.remove();
    // The heat map lies under the SVG (which is transparent), redrawn at every change of view.
    this.canvas = document.createElement("canvas");
    this.canvas.id = "heatmap";
    this.canvas.setAttribute("aria-label", "potential field of the selected piano");
    this.wrap.insertBefore(this.canvas, this.map.svg);
    this.cells = document.createElement("canvas");
    this.windBox = document.createElement("div");
    this.windBox.id = "wind";
    this.windBox.dataset.state = "none";
    this.windBox.innerHTML = `
      <svg viewBox="-12 -12 24 24" class="wind-arrow" aria-hidden="true">
        <g><line x1="-8" y1="0" x2="6" y2="0"></line><path d="M9,0 L3,-4.5 L3,4.5 z"></path></g></svg>
      <div><strong id="wind-speed">– m/s</strong><div id="wind-text" class="muted">no wind reading yet</div></div>`;
    this.wrap.appendChild(this.windBox);
    this.legend = document.createElement("div");
    this.legend.id = "offroad-legend";
    this.legend.innerHTML = `
      <label>Field of <select id="field-host"></select></label>
      <canvas class="legend-bar" width="200" height="12"></canvas>
      <div class="legend-scale"><span id="field-min">–</span><span id="field-max">–</span></div>
      <div class="legend-keys"><span class="key repulsive">repulsive (C &lt; 0)</span><span class="key attractive">attractive (C &gt; 0)</span></div>
      <div id="field-status" class="muted">no field yet</div>`;
    this.wrap.appendChild(this.legend);
    const select = this.legend.querySelector("#field-host");
    for (const p of this.site.offroad.pianos) {
      const o = document.createElement("option");
      o.value = p.host;
      o.textContent = `${p.name} (${p.host})`;
      select.appendChild(o);
    }
    select.addEventListener("change", () => this.selectField(+select.value));
    const bar = this.legend.querySelector(".legend-bar");
    const ctx = bar.getContext("2d");
    for (let i = 0; i < bar.width; i++) {
      const [r, g, b, a] = fieldColour((2 * i) / (bar.width - 1) - 1, 1);
      ctx.fillStyle = `rgba(${r},${g},${b},${a / 255})`;
      ctx.fillRect(i, 0, 1, bar.height);
    }
  }

  selectField(host) {
    this.fieldHost = host;
    const select = this.legend?.querySelector("#field-host");
    if (select && host !== null) select.value = String(host);
    for (const [h, item] of this.pianos) item.g.classList.toggle("selected", h === host);
    this.renderCells();
    this.onSelectField?.(host);
  }

  // One state message: the room and the pianos' states.
  update(m, { stale }) {
    const now = performance.now();
    const room = m.room || {};
    this.room = room;
    const view = room.offroad || null;
    if (view && Array.isArray(view.outline) && view.outline.length >= 3) {
      const key = JSON.stringify(view.outline);
      if (key !== this.outlineKey) {
        this.outlineKey = key;
        for (const item of this.pianos.values()) item.outline.setAttribute("points", pointsAttr(view.outline));
      }
    }
    // The bridge sends the fields only when they change; keep the last ones between.
    if (view && view.fields && typeof view.fields === "object") {
      this.fields = view.fields;
      this.fieldsVersion = view.fields_version ?? null;
      this.renderCells();
    }
    for (const [host, item] of this.pianos) {
      const s = m.agvs[host];
      const state = pianoState(s);
      item.g.dataset.state = state;
      item.g.classList.toggle("stale", !!stale);
      if (s && num(s.x) && num(s.y)) {
        this.place(item, { x: s.x, y: s.y, a: num(s.a) ? s.a : 0 });
        if (s.is_up && num(m.time)) this.addTracePoint(item, s, m.time, this.site.dashboard);
      }
      if (s) item.ordersAge = this.clock(this.orders, host).see(s.orders_at, now);
    }
    this.updateVisitors(room.visitors, now);
    this.updateWind(room.wind, now);
  }

  clock(map, key) {
    if (!map.has(key)) map.set(key, new ChangeClock());
    return map.get(key);
  }

  updateVisitors(visitors, now) {
    const points = visitors && Array.isArray(visitors.points) ? visitors.points : [];
    const age = visitors ? this.visitorsAt.see(visitors.at, now) : Infinity;
    const designated = this.room.offroad?.designated_visitor ?? null;
    const key = JSON.stringify([points, designated]);
    this.visitorLayer.classList.toggle("stale", age > ROOM_STALE_S);
    if (key === this.visitorKey) return;
    this.visitorKey = key;
    this.visitorLayer.replaceChildren(...points.filter((p) => num(p.x) && num(p.y)).map((p) => {
      const g = el("g", { class: "visitor", "data-id": p.id, "data-x": p.x, "data-y": p.y });
      if (p.id === designated) g.classList.add("designated");
      el("circle", { cx: p.x, cy: p.y, r: 0.3 }, g);
      this.map.label(g, p.x, p.y + 0.45, String(p.id), "visitor-label");
      return g;
    }));
  }

  updateWind(wind, now) {
    const box = this.windBox;
    if (!wind || !num(wind.speed_m_s)) {
      box.dataset.state = "none";
      this.windStale = false;
      return;
    }
    const age = this.wind.see(wind.at, now);
    this.windAge = age;
    this.windStale = age > ROOM_STALE_S;
    box.dataset.state = this.windStale ? "stale" : "fresh";
    const blows = blowingDeg(wind.direction_deg, this.site.offroad.north_deg ?? 90);
    // Screen y points down: a counter-clockwise site angle is a negative SVG rotation.
    box.querySelector(".wind-arrow g").setAttribute("transform", `rotate(${-blows})`);
    box.querySelector("#wind-speed").textContent = `${wind.speed_m_s.toFixed(1)} m/s`;
    box.dataset.speed = wind.speed_m_s;
    box.querySelector("#wind-text").textContent = this.windStale
      ? `STALE: no new reading for ${age.toFixed(0)} s`
      : `from ${fmt(wind.direction_deg, 0)}°${num(wind.acceleration_m_s2) ? ` · ${fmt(wind.acceleration_m_s2, 2)} m/s²` : ""}`;
  }

  // Paints the selected piano's field into a small canvas of one pixel per cell.
  renderCells() {
    const f = this.fieldHost !== null ? this.fields[this.fieldHost] : null;
    const status = this.legend?.querySelector("#field-status");
    const ok = f && [f.x0, f.y0, f.step, f.nx, f.ny].every(num) && f.nx > 0 && f.ny > 0 && f.step > 0
      && Array.isArray(f.values) && f.values.length === f.nx * f.ny;
    if (!ok) {
      this.cellField = null;
      if (status) status.textContent = f ? "field malformed" : "no field yet";
      this.draw();
      return;
    }
    const values = f.values.filter(num);
    const lo = num(f.min) ? f.min : Math.min(...values);
    const hi = num(f.max) ? f.max : Math.max(...values);
    const m = Math.max(Math.abs(lo), Math.abs(hi));
    this.cells.width = f.nx;
    this.cells.height = f.ny;
    const ctx = this.cells.getContext("2d");
    const image = ctx.createImageData(f.nx, f.ny);
    for (let j = 0; j < f.ny; j++) {
      for (let i = 0; i < f.nx; i++) {
        const c = fieldColour(f.values[j * f.nx + i], m);
        image.data.set(c, 4 * (j * f.nx + i));
      }
    }
    ctx.putImageData(image, 0, 0);
    this.cellField = f;
    this.legend.querySelector("#field-min").textContent = `min ${fmt(lo, 2)}`;
    this.legend.querySelector("#field-max").textContent = `max ${fmt(hi, 2)}`;
    const name = this.pianos.get(this.fieldHost)?.piano.name || this.fieldHost;
    if (status) status.textContent = `${name}: ${f.nx} × ${f.ny} cells of ${fmt(f.step, 2)} m · scale ±${fmt(m, 2)}`;
    this.draw();
  }

  // Draws the cells in the map's current view (called at every pan / zoom / resize).
  draw() {
    const canvas = this.canvas;
    if (!canvas) return;
    const dpr = window.devicePixelRatio || 1;
    const w = this.map.svg.clientWidth, h = this.map.svg.clientHeight;
    if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(h * dpr)) {
      canvas.width = Math.round(w * dpr);
      canvas.height = Math.round(h * dpr);
    }
    const ctx = canvas.getContext("2d");
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    const f = this.cellField;
    if (!f) return;
    const { tx, ty, s } = this.map.view;
    // World (metres, y up) to canvas pixels: the same transform as the SVG map.
    ctx.setTransform(s * dpr, 0, 0, -s * dpr, tx * dpr, ty * dpr);
    ctx.imageSmoothingEnabled = false;
    // Image row j holds y0 + j·step: with the y flip it is drawn upwards from y0.
    ctx.drawImage(this.cells, f.x0, f.y0, f.nx * f.step, f.ny * f.step);
  }
}
