// transhumus dashboard: one websocket to ws-bridge, a map, a panel per tree, controls and alerts.
// Plain ES modules, no build step. window.dashboard exposes the live model for the browser tests.

import { SiteMap, insidePolygon, colourOf } from "./map.js";
import { drawSapflow } from "./chart.js";
import { OffroadView, pianoState } from "./offroad.js";

const TOKEN_KEY = "transhumus.operatorToken";
const GOAL_STATES = { "-1": "no goal yet", 0: "seeking unexplored", 1: "seeking sun", 2: "seeking shade", 3: "operator destination", 4: "random" };
const TOGGLES = [
  ["stop", "Stopped", "Stop", "stop"],
  ["boost", "Boost on", "Boost", ""],
  ["smoothe", "Turret smoothing", "Turret smoothing", ""],
  ["smoothe_speed", "Speed smoothing", "Speed smoothing", ""],
  ["reverse", "Reversal allowed", "Reversal", ""],
  ["back", "Backing out", "Back out", ""],
];

const $ = (sel) => document.querySelector(sel);
const model = {
  site: null, agvs: {}, history: {}, held: [], age: null, bus: false, time: null,
  connection: "connecting", token: localStorage.getItem(TOKEN_KEY) || "",
  selected: null, alerts: [], active: new Set(), lastMessage: 0, nextId: 1, pending: new Map(),
  frozen: {},
};
window.dashboard = { model, map: null, toScreen: (x, y) => map.toScreen(x, y) };

const map = new SiteMap($("#map"), { onTap: onMapTap });
window.dashboard.map = map;
// Only used on a site with an [offroad] table (pianos); tree sites never touch it.
let offroad = null;

// ---------- connection ----------
let socket = null;
let backoff = 500;
let retryTimer = null;

function connect() {
  clearTimeout(retryTimer);
  setConnection("connecting");
  const url = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`;
  socket = new WebSocket(url);
  socket.onopen = () => { backoff = 500; setConnection("connected"); };
  socket.onmessage = (event) => {
    model.lastMessage = performance.now();
    let message;
    try { message = JSON.parse(event.data); } catch { return; }
    handle(message);
  };
  socket.onclose = () => {
    socket = null;
    const delay = Math.min(backoff, 10000) * (0.8 + 0.4 * Math.random());
    backoff = Math.min(backoff * 2, 10000);
    setConnection("disconnected", delay);
    retryTimer = setTimeout(connect, delay);
  };
  socket.onerror = () => socket && socket.close();
}

function setConnection(state, retryIn) {
  model.connection = state;
  const conn = $("#conn");
  conn.dataset.state = state;
  $("#conn-text").textContent =
    state === "connected" ? "Connected" :
    state === "connecting" ? "Connecting…" :
    `Disconnected — retrying in ${Math.round(retryIn / 1000)} s`;
  document.body.classList.toggle("disconnected", state !== "connected");
  refreshControls();
}

// ---------- messages ----------
function handle(m) {
  switch (m.type) {
    case "site": setSite(m); break;
    case "history": setHistory(m); break;
    case "state": setState(m); break;
    case "ack": onAck(m); break;
    case "error": onError(m); break;
  }
}

function setSite(site) {
  const same = model.site && model.site.name === site.name;
  model.site = site;
  $("#site-name").textContent = `${site.name}${site.description ? " — " + site.description : ""}`;
  if (same) return;
  map.setSite(site);
  if (site.offroad) {
    offroad ||= new OffroadView(map, $("#map-wrap"), { colourOf, onSelectField });
    map.onView = () => offroad.draw();
    offroad.setSite(site);
    window.dashboard.offroad = offroad;
    $("#map-hint").textContent = "Pianos follow the potential field: use Stop on a panel to stop one.";
  }
  document.body.classList.toggle("offroad", !!site.offroad);
  buildPanels(site);
  if (site.offroad) buildPianoPanels(site);
  if (model.selected === null && site.agvs.length) select(site.agvs[0].host);
}

function onSelectField(host) {
  for (const [h, p] of pianoPanels) p.classList.toggle("selected", h === host);
}

function setHistory(h) {
  model.historyHours = h.hours;
  for (const agv of model.site.agvs) {
    const points = h.agvs[agv.host] || [];
    model.history[agv.host] = points;
    map.setTrace(agv.host, points);
  }
  if (offroad && model.site.offroad) for (const p of model.site.offroad.pianos) offroad.setTrace(p.host, h.agvs[p.host] || []);
}

function setState(m) {
  model.agvs = m.agvs; model.held = m.held || []; model.age = m.age; model.bus = m.bus; model.time = m.time;
  const dash = model.site.dashboard;
  const stale = isStale();
  document.body.classList.toggle("stale", stale);
  $("#bus-info").textContent = m.age === null ? "no state from the trajectory yet" :
    stale ? `last state ${m.age.toFixed(0)} s ago` : `trajectory: ${m.trajectory || "?"}`;
  for (const agv of model.site.agvs) {
    const s = m.agvs[agv.host];
    if (!s) continue;
    recordPoint(agv.host, s, m.time);
    map.update(agv.host, s, { stale: stale || !s.is_up, selected: model.selected === agv.host });
    updatePanel(agv, s, stale);
  }
  if (offroad && model.site.offroad) {
    offroad.update(m, { stale });
    for (const piano of model.site.offroad.pianos) {
      const s = m.agvs[piano.host];
      if (s) updatePianoPanel(piano, s, stale);
    }
  }
  evaluateAlerts(m, dash);
  refreshControls();
}

function isStale() {
  const dash = model.site?.dashboard || { stale_after: 3 };
  return model.connection !== "connected" || model.age === null || model.age > dash.stale_after;
}

// Same decimation as the bridge: a point per 5 cm moved or 2 s.
function recordPoint(host, s, time) {
  const points = (model.history[host] ||= []);
  const last = points[points.length - 1];
  const dash = model.site.dashboard;
  if (last) {
    const dt = time - last[0];
    const moved = Math.hypot(s.x - last[1], s.y - last[2]);
    if (!(dt >= dash.history_max_interval || (dt >= 0.2 && moved >= dash.history_min_distance))) return;
  }
  points.push([time, s.x, s.y, s.a, ...s.granier, ...s.gm]);
  const horizon = time - dash.history_hours * 3600;
  while (points.length && points[0][0] < horizon) points.shift();
  map.addTracePoint(host, { x: s.x, y: s.y, a: s.a });
}

// ---------- panels ----------
const panels = new Map();

function buildPanels(site) {
  const root = $("#agvs");
  root.replaceChildren();
  panels.clear();
  site.agvs.forEach((agv, index) => {
    const p = document.createElement("article");
    p.className = "agv-panel";
    p.id = `agv-${agv.host}`;
    p.dataset.host = agv.host;
    p.innerHTML = `
      <header><span class="swatch" style="background:${colourOf(index)}"></span>
        <h3>${escapeHtml(agv.name || "tree")} · AGV ${agv.host} <span class="muted">(${escapeHtml(agv.zone)})</span></h3>
        <button class="small select">Select</button></header>
      <dl class="fields"></dl>
      <div class="controls"></div>
      <canvas class="sapflow" aria-label="sap flow of AGV ${agv.host}"></canvas>`;
    p.querySelector(".select").addEventListener("click", () => select(agv.host));
    const controls = p.querySelector(".controls");
    for (const [field, , label, cls] of TOGGLES) {
      const b = document.createElement("button");
      b.dataset.field = field;
      b.className = cls;
      b.textContent = label;
      b.disabled = true;
      b.addEventListener("click", () => toggle(agv.host, field));
      controls.appendChild(b);
    }
    root.appendChild(p);
    panels.set(agv.host, p);
  });
}

// ---------- piano panels (offroad site) ----------
const pianoPanels = new Map();

function buildPianoPanels(site) {
  const root = $("#agvs");
  pianoPanels.clear();
  site.offroad.pianos.forEach((piano, index) => {
    const p = document.createElement("article");
    p.className = "agv-panel piano-panel";
    p.id = `agv-${piano.host}`;
    p.dataset.host = piano.host;
    p.innerHTML = `
      <header><span class="swatch" style="background:${colourOf(index)}"></span>
        <h3>${escapeHtml(piano.name)} · piano ${piano.host} <span class="state-chip muted"></span></h3>
        <button class="small select">Show field</button></header>
      <dl class="fields"></dl>
      <div class="controls"></div>`;
    p.querySelector(".select").addEventListener("click", () => offroad && offroad.selectField(piano.host));
    const b = document.createElement("button");
    b.dataset.field = "stop";
    b.className = "stop";
    b.textContent = "Stop";
    b.disabled = true;
    b.addEventListener("click", () => toggle(piano.host, "stop"));
    p.querySelector(".controls").appendChild(b);
    root.appendChild(p);
    pianoPanels.set(piano.host, p);
  });
  onSelectField(offroad ? offroad.fieldHost : null);
}

const PIANO_STATES = { ok: "moving freely", down: "not seen", stop: "stopped", restrained: "restrained" };

function updatePianoPanel(piano, s, stale) {
  const p = pianoPanels.get(piano.host);
  if (!p) return;
  p.classList.toggle("stale", stale || !s.is_up);
  const state = pianoState(s);
  p.dataset.state = state;
  p.querySelector(".state-chip").textContent = `(${PIANO_STATES[state]})`;
  const pair = (v, d) => (Array.isArray(v) && v.length === 2 ? `${fmt(v[0], d)} / ${fmt(v[1], d)}` : "–");
  const seen = s.seen_age === null || s.seen_age === undefined ? "never" : `${fmt(s.seen_age, 1)} s ago`;
  const ordersAge = offroad?.pianos.get(piano.host)?.ordersAge;
  const orders = s.orders_at ? `${s.orders_at.slice(11, 19)}${ordersAge > 1 ? ` — unchanged for ${fmt(ordersAge, 0)} s` : ""}` : "none yet";
  const restraint = s.restraint ?? "–";
  const rows = [
    ["pose", `x ${fmt(s.x)} m, y ${fmt(s.y)} m, ${deg(s.a)}`],
    ["wheels L / R", `${pair(s.wheels, 2)} rad/s`],
    ["drive v / ω", Array.isArray(s.drive) ? `${fmt(s.drive[0], 2)} m/s / ${fmt(s.drive[1], 2)} rad/s` : "–"],
    ["restraint", restraint, ["blocked", "stale_pose", "operator_stop"].includes(restraint)],
    ["shocks", s.shocks ?? "–"],
    ["is up", s.is_up ? "yes" : "NO", !s.is_up],
    ["anomaly", s.anomaly ? "YES" : "no", !!s.anomaly],
    ["status", s.status],
    ["orders", orders, ordersAge > 1 && !!s.orders_at],
    ["last seen", seen],
  ];
  const dl = p.querySelector(".fields");
  dl.replaceChildren(...rows.flatMap(([k, v, bad]) => {
    const dt = document.createElement("dt"); dt.textContent = k;
    const dd = document.createElement("dd"); dd.textContent = v; dd.dataset.field = k;
    if (bad) dd.className = "flag-bad";
    return [dt, dd];
  }));
  const b = p.querySelector('button[data-field="stop"]');
  b.setAttribute("aria-pressed", String(!!s.stop));
  b.textContent = s.stop ? "Stopped — Resume" : "Stop";
}

function select(host) {
  model.selected = host;
  for (const [h, p] of panels) p.classList.toggle("selected", h === host);
  const agv = model.site.agvs.find((a) => a.host === host);
  $("#map-hint").textContent = `Tap the map to send AGV ${host}${agv?.name ? " (" + agv.name + ")" : ""} to a destination.`;
}

const fmt = (x, d = 2) => (typeof x === "number" && isFinite(x) ? x.toFixed(d) : "–");
const deg = (r) => fmt((r * 180) / Math.PI, 0) + "°";

function updatePanel(agv, s, stale) {
  const p = panels.get(agv.host);
  if (!p) return;
  p.classList.toggle("stale", stale || !s.is_up);
  const goal = GOAL_STATES[s.state] ?? `state ${s.state}`;
  const waiting = s.waiting > 0 ? ` — waiting ${fmt(s.waiting, 0)} s` : "";
  const seen = s.seen_age === null || s.seen_age === undefined ? "never" : `${fmt(s.seen_age, 1)} s ago`;
  const rows = [
    ["pose", `x ${fmt(s.x)} m, y ${fmt(s.y)} m, ${deg(s.a)}`],
    ["v / ω / θ", `${fmt(s.v)} / ${fmt(s.w)} / ${deg(s.t)}`],
    ["goal", `${goal}${waiting} → (${fmt(s.goal[0], 1)}, ${fmt(s.goal[1], 1)})`],
    ["explored", `${fmt(100 * s.explored, 0)} %`],
    ["turret turns", `${s.nt.join(" / ")}${s.reversed.some(Boolean) ? " · reversed " + s.reversed.map((r) => (r ? "R" : "·")).join("") : ""}`],
    ["status", s.status],
    ["errors", s.errors || "–"],
    ["is up", s.is_up ? "yes" : "NO", !s.is_up],
    ["inside zone", s.inside ? "yes" : "NO", !s.inside],
    ["last seen", seen],
    ["probes", `${s.granier.map((g) => fmt(g, 2)).join(" ")} → ${s.gm.map((g) => fmt(g, 2)).join(" ")}`],
  ];
  const dl = p.querySelector(".fields");
  dl.replaceChildren(...rows.flatMap(([k, v, bad]) => {
    const dt = document.createElement("dt"); dt.textContent = k;
    const dd = document.createElement("dd"); dd.textContent = v; dd.dataset.field = k;
    if (bad) dd.className = "flag-bad";
    return [dt, dd];
  }));
  for (const [field, on, off] of TOGGLES) {
    const b = p.querySelector(`button[data-field="${field}"]`);
    const value = !!s[field];
    b.setAttribute("aria-pressed", String(value));
    b.textContent = field === "stop" ? (value ? "Stopped — Resume" : "Stop") : value ? `${on} ✓` : off;
  }
  const now = model.time || Date.now() / 1000;
  if (!p.chartAt || performance.now() - p.chartAt > 2000) {
    p.chartAt = performance.now();
    drawSapflow(p.querySelector("canvas"), model.history[agv.host] || [], model.site.dashboard.history_hours, now);
  }
}

function canCommand() {
  return model.connection === "connected" && !!model.token && model.site && !model.site.dashboard.view_only;
}

function refreshControls() {
  const ok = !!canCommand();
  for (const b of document.querySelectorAll(".controls button")) b.disabled = !ok;
  $("#stop-all").disabled = !ok;
  $("#resume-all").disabled = !ok;
  $("#token-state").textContent = model.site?.dashboard.view_only ? "View only (bridge)" : model.token ? "Operator" : "View only";
}

// ---------- commands ----------
function send(message, describe) {
  if (!socket || socket.readyState !== WebSocket.OPEN) { toast("Not connected: command not sent", true); return; }
  const id = model.nextId++;
  model.pending.set(id, describe);
  socket.send(JSON.stringify({ ...message, id, token: model.token }));
}

function toggle(host, field) {
  const s = model.agvs[host];
  if (!s) return;
  const value = !s[field];
  const piano = model.site.offroad?.pianos.find((p) => p.host === host);
  const who = piano ? `Piano ${host} (${piano.name})` : `AGV ${host}`;
  send({ type: "command", host, set: { [field]: value } }, `${who}: ${field} ${value ? "on" : "off"}`);
}

function onAck(m) {
  const what = model.pending.get(m.id) || m.command;
  model.pending.delete(m.id);
  toast(`Done: ${what}`);
}

function onError(m) {
  model.pending.delete(m.id);
  toast(`Refused: ${m.message}`, true);
  if (/token/.test(m.message)) $("#token-state").textContent = "Token refused";
}

function onMapTap(point) {
  if (!model.site) return;
  if (model.site.offroad && !model.site.zones.length) {
    toast("Pianos take no destination: they follow the potential field (use Stop on a panel)", true);
    return;
  }
  const zone = model.site.zones.find((z) => insidePolygon(point, z.polygon));
  if (!zone) { toast("That point is outside every zone", true); return; }
  const inZone = model.site.agvs.filter((a) => a.zone === zone.name);
  let agv = inZone.find((a) => a.host === model.selected);
  if (!agv && inZone.length === 1) agv = inZone[0];
  if (!agv) { toast(`Select the tree of zone ${zone.name} to move first`, true); return; }
  if (!canCommand()) { toast(model.token ? "Not connected" : "Enter the operator token to set destinations", true); return; }
  select(agv.host);
  map.showPick(point);
  const [x, y] = point.map((v) => Math.round(v * 100) / 100);
  $("#confirm-text").textContent = `Send AGV ${agv.host}${agv.name ? " (" + agv.name + ")" : ""} to x ${x} m, y ${y} m?`;
  const dialog = $("#confirm");
  dialog.onclose = () => {
    map.showPick(null);
    if (dialog.returnValue === "ok") send({ type: "command", host: agv.host, set: { destination: [x, y] } }, `AGV ${agv.host} → (${x}, ${y})`);
  };
  dialog.returnValue = "";
  dialog.showModal();
}

$("#stop-all").addEventListener("click", () => send({ type: "stop_all" }, "stop all"));
$("#resume-all").addEventListener("click", () => {
  $("#confirm-text").textContent = model.site?.offroad && !model.site.agvs.length
    ? "Resume every piano? They will start moving again."
    : "Resume every tree? They will start moving again.";
  const dialog = $("#confirm");
  dialog.onclose = () => { if (dialog.returnValue === "ok") send({ type: "resume_all" }, "resume all"); };
  dialog.returnValue = "";
  dialog.showModal();
});
$("#token-button").addEventListener("click", () => {
  $("#token-input").value = model.token;
  const dialog = $("#token-dialog");
  dialog.onclose = () => {
    if (dialog.returnValue === "save") model.token = $("#token-input").value.trim();
    if (dialog.returnValue === "forget") model.token = "";
    if (model.token) localStorage.setItem(TOKEN_KEY, model.token); else localStorage.removeItem(TOKEN_KEY);
    refreshControls();
  };
  dialog.returnValue = "";
  dialog.showModal();
});
$("#zoom-in").addEventListener("click", () => map.zoomCentre(1.4));
$("#zoom-out").addEventListener("click", () => map.zoomCentre(1 / 1.4));
$("#zoom-fit").addEventListener("click", () => map.fit());
$("#show-traces").addEventListener("change", (e) => map.setTraces(e.target.checked));
$("#show-wheels").addEventListener("change", (e) => map.setWheels(e.target.checked));

// ---------- alerts ----------
function evaluateAlerts(m, dash) {
  const now = new Date();
  const conditions = [];
  if (m.age !== null && m.age > dash.stale_after) conditions.push(["bridge", "no_state", `No state from the trajectory for ${m.age.toFixed(0)} s`]);
  for (const agv of model.site.agvs) {
    const s = m.agvs[agv.host];
    if (!s) continue;
    const h = agv.host;
    if (!s.is_up) conditions.push([h, "not_up", `AGV ${h} not seen (is_up false)`]);
    if (s.is_up && !s.inside) conditions.push([h, "outside", `AGV ${h} outside its zone ${agv.zone}`]);
    const err = (s.errors || "").trim();
    if (s.is_up && err && err !== "-" && err !== "Not connected") conditions.push([h, "error", `AGV ${h} error: ${err}`]);
    if (s.waiting > dash.deadlock_wait) conditions.push([h, "deadlock", `AGV ${h} waiting for ${s.waiting.toFixed(0)} s (deadlock?) — tap the map to give it a destination`]);
    if (/locali[sz]|ubisense|lost/i.test(`${s.status} ${s.errors}`)) conditions.push([h, "localisation", `AGV ${h} localisation lost: ${s.status}`]);
    // A pose that does not change while the wheels turn means the localisation stopped updating.
    const f = (model.frozen[h] ||= { x: s.x, y: s.y, since: performance.now() });
    const driving = s.vm.some((v) => Math.abs(v) > 1);
    if (Math.hypot(s.x - f.x, s.y - f.y) > 1e-4 || !driving) model.frozen[h] = { x: s.x, y: s.y, since: performance.now() };
    else if (s.is_up && performance.now() - f.since > Math.max(10, 3 * dash.stale_after) * 1000)
      conditions.push([h, "localisation", `AGV ${h} pose frozen while its wheels turn (localisation lost, or stuck)`]);
  }
  if (offroad && model.site.offroad) conditions.push(...offroad.alertConditions(m));
  const nowActive = new Set();
  for (const [host, kind, text] of conditions) {
    const key = `${host}:${kind}`;
    nowActive.add(key);
    const existing = model.alerts.find((a) => a.key === key);
    if (existing) { existing.text = text; existing.active = true; continue; }
    if (!model.active.has(key)) model.alerts.unshift({ key, host, kind, text, since: now, active: true });
  }
  for (const a of model.alerts) if (!nowActive.has(a.key)) a.active = false;
  model.active = nowActive;
  renderAlerts();
}

function renderAlerts() {
  const ul = $("#alerts");
  const count = model.alerts.length;
  $("#alert-count").textContent = count;
  $("#alert-count").classList.toggle("hot", count > 0);
  $("#ack-all").disabled = count === 0;
  if (!count) { ul.innerHTML = '<li class="empty muted">No alert.</li>'; return; }
  const signature = model.alerts.map((a) => `${a.key}${a.active}${a.text}`).join("|");
  if (ul.dataset.signature === signature) return;
  ul.dataset.signature = signature;
  ul.replaceChildren(...model.alerts.map((a) => {
    const li = document.createElement("li");
    li.className = `alert${a.active ? "" : " cleared"}`;
    li.dataset.kind = a.kind;
    li.dataset.host = a.host;
    const what = document.createElement("div");
    what.className = "what";
    what.textContent = a.text + (a.active ? "" : " (cleared)");
    const time = document.createElement("time");
    time.textContent = `since ${a.since.toLocaleTimeString()}`;
    what.appendChild(time);
    const ack = document.createElement("button");
    ack.className = "small";
    ack.textContent = "Acknowledge";
    ack.addEventListener("click", () => acknowledge(a.key));
    li.append(what, ack);
    return li;
  }));
}

function acknowledge(key) {
  model.alerts = model.alerts.filter((a) => a.key !== key);
  renderAlerts();
}
$("#ack-all").addEventListener("click", () => { model.alerts = []; renderAlerts(); });

// ---------- misc ----------
let toastTimer = null;
function toast(text, error = false) {
  const t = $("#toast");
  t.textContent = text;
  t.className = error ? "error" : "";
  t.hidden = false;
  clearTimeout(toastTimer);
  toastTimer = setTimeout(() => (t.hidden = true), 4000);
}

function escapeHtml(text) {
  return String(text).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c]);
}

// Data that stops arriving goes grey even if the socket looks open.
setInterval(() => {
  if (model.connection === "connected" && performance.now() - model.lastMessage > 3000) {
    document.body.classList.add("stale");
  }
}, 1000);

refreshControls();
connect();
