// transhumus dashboard: one websocket to ws-bridge, a map, a panel per tree, controls and alerts.
// Plain ES modules, no build step. window.dashboard exposes the live model for the browser tests.

import { SiteMap, colourOf } from "./map.js";
import { drawSapflow } from "./chart.js";
import { OffroadView, pianoState } from "./offroad.js";

const TOKEN_KEY = "transhumus.operatorToken";
const OPERATOR_KEY = "transhumus.operatorName";
// The goal-state labels and the operator's toggles come with the site message (site.dashboard),
// from the definitions the bridge and the trajectory use.
const goalLabel = (state) => model.site?.dashboard?.goal_states?.[state] ?? `state ${state}`;
const toggles = () => model.site?.dashboard?.toggles ?? [];

const $ = (sel) => document.querySelector(sel);
const model = {
  site: null, agvs: {}, history: {}, held: [], age: null, bus: false, time: null,
  connection: "connecting", token: localStorage.getItem(TOKEN_KEY) || "",
  operator: localStorage.getItem(OPERATOR_KEY) || "",
  // The shared alert board, as the bridge computes it (the same on every tablet).
  selected: null, alerts: [], lastMessage: 0, nextId: 1, pending: new Map(),
  // Replay mode: the recording's timeline (site.replay) and where the playhead is (state.replay).
  replay: null, playhead: null,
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
    case "alerts": renderAlerts(m.alerts); break;
    case "ack": onAck(m); break;
    case "pick": onPick(m); break;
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
  setReplay(site.replay || null);
  refreshIncidents();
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
  if (model.replay && model.time !== null && m.time < model.time - 1) clearTraces();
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
  if (m.alerts) renderAlerts(m.alerts);
  if (m.replay) updateTimeline(m);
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
    for (const { field, off } of toggles()) {
      const b = document.createElement("button");
      b.dataset.field = field;
      b.className = field === "stop" ? "stop" : "";
      b.textContent = off;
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

// Why the trajectory's motion guard brakes a tree (its `restraint`).
const TREE_RESTRAINTS = { border: "near the zone border", obstacle: "near an obstacle", tree: "near another tree" };

function updatePanel(agv, s, stale) {
  const p = panels.get(agv.host);
  if (!p) return;
  p.classList.toggle("stale", stale || !s.is_up);
  const goal = goalLabel(s.state);
  const waiting = (s.waiting > 0 ? ` — waiting ${fmt(s.waiting, 0)} s` : "")
    + (s.waits > 0 ? ` · ${s.waits} wait${s.waits === 1 ? "" : "s"} so far` : "");
  const seen = s.seen_age === null || s.seen_age === undefined ? "never" : `${fmt(s.seen_age, 1)} s ago`;
  const braking = s.restraint ? ` — braking, ${TREE_RESTRAINTS[s.restraint] ?? s.restraint}` : "";
  const rows = [
    ["pose", `x ${fmt(s.x)} m, y ${fmt(s.y)} m, ${deg(s.a)}`],
    ["v / ω / θ", `${fmt(s.v)} / ${fmt(s.w)} / ${deg(s.t)}${braking}`],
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
  for (const { field, on, off } of toggles()) {
    const b = p.querySelector(`button[data-field="${field}"]`);
    if (!b) continue;
    const value = !!s[field];
    b.setAttribute("aria-pressed", String(value));
    b.textContent = value ? on : off;
  }
  const now = model.time || Date.now() / 1000;
  if (!p.chartAt || performance.now() - p.chartAt > 2000) {
    p.chartAt = performance.now();
    drawSapflow(p.querySelector("canvas"), model.history[agv.host] || [], model.site.dashboard.history_hours, now);
  }
}

function canCommand() {
  return model.connection === "connected" && !!model.token && model.site && !model.site.dashboard.view_only && !model.replay;
}

function refreshControls() {
  const ok = !!canCommand();
  for (const b of document.querySelectorAll(".controls button")) b.disabled = !ok;
  $("#stop-all").disabled = !ok;
  $("#resume-all").disabled = !ok;
  $("#token-state").textContent = model.replay ? "Replay" : model.site?.dashboard.view_only ? "View only (bridge)" : model.token ? "Operator" : "View only";
}

// ---------- commands ----------
function send(message, describe, quiet = false) {
  if (!socket || socket.readyState !== WebSocket.OPEN) { toast("Not connected: command not sent", true); return; }
  const id = model.nextId++;
  model.pending.set(id, { describe, quiet });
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
  const pending = model.pending.get(m.id);
  model.pending.delete(m.id);
  if (!pending?.quiet) toast(`Done: ${pending?.describe || m.command}`);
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
  // Which tree the tap is for is the bridge's answer (the site's one rule), not a copy of it here.
  const at = point.map((v) => Math.round(v * 100) / 100);
  send({ type: "pick", at, selected: model.selected ?? null }, "pick", true);
}

function onPick(m) {
  model.pending.delete(m.id);
  const agv = model.site?.agvs.find((a) => a.host === m.host);
  if (!agv) return;
  if (!canCommand()) { toast(model.token ? "Not connected" : "Enter the operator token to set destinations", true); return; }
  select(agv.host);
  const [x, y] = m.at;
  map.showPick([x, y]);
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
  $("#operator-input").value = model.operator;
  const dialog = $("#token-dialog");
  dialog.onclose = () => {
    if (dialog.returnValue === "save") {
      model.token = $("#token-input").value.trim();
      model.operator = $("#operator-input").value.trim();
      if (model.operator) localStorage.setItem(OPERATOR_KEY, model.operator); else localStorage.removeItem(OPERATOR_KEY);
    }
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
// The bridge runs the alert rules (transhumus-alerts) and sends the board with every state: an alert
// stays until acknowledged and cleared; who acknowledged it, and when, is the same on every tablet.
const clock = (t) => new Date(t * 1000).toLocaleTimeString();

function renderAlerts(entries) {
  model.alerts = entries;
  const ul = $("#alerts");
  const open = entries.filter((a) => !a.acknowledged).length;
  $("#alert-count").textContent = open;
  $("#alert-count").classList.toggle("hot", open > 0);
  $("#ack-all").disabled = open === 0 || !!model.replay;
  if (!entries.length) { ul.innerHTML = '<li class="empty muted">No alert.</li>'; ul.dataset.signature = ""; return; }
  const signature = entries.map((a) => `${a.key}${a.since}${a.active}${a.text}${a.acknowledged?.by}`).join("|");
  if (ul.dataset.signature === signature) return;
  ul.dataset.signature = signature;
  ul.replaceChildren(...entries.map((a) => {
    const li = document.createElement("li");
    li.className = `alert${a.active ? "" : " cleared"}${a.acknowledged ? " acknowledged" : ""}`;
    li.dataset.kind = a.kind;
    li.dataset.host = a.host;
    li.dataset.key = a.key;
    const what = document.createElement("div");
    what.className = "what";
    what.textContent = a.text + (a.active ? "" : " (cleared)");
    const time = document.createElement("time");
    time.textContent = `since ${clock(a.since)}`;
    what.appendChild(time);
    if (a.acknowledged) {
      const by = document.createElement("span");
      by.className = "ack-by";
      by.textContent = `acknowledged by ${a.acknowledged.by} at ${clock(a.acknowledged.at)}`;
      what.appendChild(by);
      li.append(what);
      return li;
    }
    const ack = document.createElement("button");
    ack.className = "small ack";
    ack.textContent = "Acknowledge";
    ack.disabled = !!model.replay;
    ack.addEventListener("click", () => acknowledge(a));
    li.append(what, ack);
    return li;
  }));
}

function acknowledge(a) {
  send({ type: "ack_alert", key: a.key, since: a.since, operator: model.operator || null }, `acknowledged ${a.text}`);
}
$("#ack-all").addEventListener("click", () => send({ type: "ack_all", operator: model.operator || null }, "acknowledged every alert"));

// ---------- replay ----------
// `ws-bridge --replay FILE.mcap`: the page shows a recording; commands are greyed out (and the bridge
// refuses them anyway); the timeline plays, pauses, changes speed and seeks on the bridge, for every page.
let seeking = false;

function setReplay(replay) {
  model.replay = replay;
  document.body.classList.toggle("replay", !!replay);
  $("#replay-banner").hidden = !replay;
  $("#timeline").hidden = !replay;
  if (!replay) return;
  $("#replay-file").textContent = replay.file + (replay.cut_short ? " (cut short)" : "");
  const seek = $("#replay-seek");
  seek.min = replay.start; seek.max = replay.end;
  const speeds = $("#replay-speed");
  speeds.replaceChildren(...replay.speeds.map((x) => {
    const o = document.createElement("option");
    o.value = x; o.textContent = `×${x}`;
    return o;
  }));
  const span = Math.max(replay.end - replay.start, 1e-3);
  $("#replay-marks").replaceChildren(...replay.incidents.map((i) => {
    const mark = document.createElement("span");
    mark.className = "incident-mark";
    mark.style.left = `${(100 * (i.at - replay.start)) / span}%`;
    mark.dataset.at = i.at;
    mark.dataset.kind = i.kind;
    mark.title = `${new Date(i.at * 1000).toISOString().slice(11, 19)} UTC — ${i.text}`;
    mark.addEventListener("click", () => control({ action: "seek", at: Math.max(replay.start, i.at - 5) }));
    return mark;
  }));
  $("#map-hint").textContent = "Replay of a recording: commands are disabled.";
  $("#audit-wrap").hidden = false;
  $("#audit-note").textContent = replay.audit_kept < replay.audit_total
    ? `(the first ${replay.audit_kept} of ${replay.audit_total})` : `(${replay.audit_total} in the file)`;
}

// The audit channel of the recording: who commanded what, newest first, up to the frame shown.
function renderAudit(audit, position) {
  const items = (audit || []).map((e) => {
    const li = document.createElement("li");
    li.className = e.accepted ? "accepted" : "refused";
    li.dataset.host = e.host;
    li.dataset.sender = e.sender;
    li.dataset.at = e.at;
    li.dataset.fields = e.fields.join(",");
    li.dataset.verdict = e.accepted ? "accepted" : "refused";
    const when = new Date(e.at * 1000).toISOString().slice(11, 19);
    const ago = Math.max(0, position - e.at);
    const target = /^[0-9]+$/.test(e.host) ? `AGV ${e.host}` : e.host;
    li.innerHTML = `<span class="muted">${when} (${ago < 60 ? ago.toFixed(0) + " s" : Math.round(ago / 60) + " min"} before)</span> `
      + `<strong>${escapeHtml(e.sender)}</strong> → ${escapeHtml(target)}: <code>${escapeHtml(e.patch)}</code>`
      + (e.accepted ? "" : ` <span class="verdict">refused: ${escapeHtml(e.reason || "?")}</span>`);
    return li;
  });
  if (!items.length) {
    const li = document.createElement("li");
    li.className = "empty muted";
    li.textContent = "No command up to here.";
    items.push(li);
  }
  $("#audit").replaceChildren(...items);
}

function control(c) {
  send({ type: "replay", ...c }, `replay: ${c.action}`, true);
}

function updateTimeline(m) {
  const r = m.replay;
  model.playhead = r;
  $("#replay-time").textContent = `${new Date(r.position * 1000).toISOString().replace("T", " ").slice(0, 19)} UTC`;
  $("#replay-time").dataset.position = r.position;
  if (!seeking) $("#replay-seek").value = r.position;
  $("#replay-play").textContent = r.playing ? "Pause" : "Play";
  $("#replay-play").dataset.playing = r.playing;
  $("#replay-speed").value = r.speed;
  renderAudit(r.audit, r.frame_time ?? r.position);
  const left = model.replay.end - r.position;
  $("#replay-clock").textContent = `${Math.floor(left / 60)} min ${Math.round(left % 60)} s left`;
}

function clearTraces() {
  for (const host of Object.keys(model.history)) {
    model.history[host] = [];
    map.setTrace(Number(host), []);
  }
}

$("#replay-play").addEventListener("click", () => control({ action: model.playhead?.playing ? "pause" : "play" }));
$("#replay-speed").addEventListener("change", (e) => control({ action: "speed", speed: Number(e.target.value) }));
$("#replay-seek").addEventListener("input", () => { seeking = true; });
$("#replay-seek").addEventListener("change", (e) => { seeking = false; control({ action: "seek", at: Number(e.target.value) }); });

// ---------- incident files (record --dump-on-alert, listed by the bridge with --incidents) ----------
async function refreshIncidents() {
  let listing;
  try { listing = await (await fetch("/api/incidents")).json(); } catch { return; }
  const files = listing.files || [];
  $("#incidents-wrap").hidden = !listing.dir;
  $("#incidents").replaceChildren(...(files.length ? files : [{ name: "No incident file." }]).map((f) => {
    const li = document.createElement("li");
    li.textContent = f.bytes === undefined ? f.name : `${f.name} (${(f.bytes / 1024).toFixed(0)} KiB)`;
    if (f.bytes !== undefined) li.dataset.file = f.name;
    return li;
  }));
}
setInterval(refreshIncidents, 30000);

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
