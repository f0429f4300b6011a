// Sap-flow chart of one tree on a canvas: raw Granier probes (solid, left scale) and normalised
// values gm (dashed, 0..1) over the history horizon.

const PROBE_COLOURS = ["#2c6e49", "#1f5fa8", "#b26a00"];

export function drawSapflow(canvas, points, hours, now) {
  const dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth, h = canvas.clientHeight;
  if (!w || !h) return;
  if (canvas.width !== Math.round(w * dpr)) { canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr); }
  const ctx = canvas.getContext("2d");
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.clearRect(0, 0, w, h);
  ctx.font = "11px system-ui, sans-serif";
  const t1 = now;
  let t0 = now - Math.max(hours, 0.01) * 3600;
  const visible = points.filter((p) => p[0] >= t0);
  // A young history fills the width instead of hugging the right edge.
  if (visible.length) t0 = Math.min(visible[0][0], t1 - 60);
  ctx.fillStyle = "#6b6f68";
  if (visible.length < 2) {
    ctx.fillText("sap flow: waiting for data", 8, h / 2);
    return;
  }
  let lo = Infinity, hi = -Infinity;
  for (const p of visible) for (let i = 4; i < 7; i++) { lo = Math.min(lo, p[i]); hi = Math.max(hi, p[i]); }
  if (hi - lo < 1e-6) { hi += 0.5; lo -= 0.5; }
  const left = 34, right = w - 6, top = 6, bottom = h - 16;
  const X = (t) => left + ((t - t0) / (t1 - t0)) * (right - left);
  const Y = (v, a, b) => bottom - ((v - a) / (b - a)) * (bottom - top);
  ctx.strokeStyle = "#e2ddd0";
  ctx.lineWidth = 1;
  ctx.beginPath();
  ctx.moveTo(left, top); ctx.lineTo(left, bottom); ctx.lineTo(right, bottom);
  ctx.stroke();
  ctx.fillText(hi.toFixed(1), 2, top + 8);
  ctx.fillText(lo.toFixed(1), 2, bottom);
  const span = hours >= 2 ? 3600 : 600;
  for (let t = Math.ceil(t0 / span) * span; t <= t1; t += span) {
    const d = new Date(t * 1000);
    ctx.fillText(`${String(d.getHours()).padStart(2, "0")}:${String(d.getMinutes()).padStart(2, "0")}`, X(t) - 14, h - 3);
  }
  for (let i = 0; i < 3; i++) {
    ctx.strokeStyle = PROBE_COLOURS[i];
    ctx.setLineDash([]);
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    visible.forEach((p, k) => (k ? ctx.lineTo : ctx.moveTo).call(ctx, X(p[0]), Y(p[4 + i], lo, hi)));
    ctx.stroke();
    ctx.setLineDash([4, 3]);
    ctx.lineWidth = 1;
    ctx.beginPath();
    visible.forEach((p, k) => (k ? ctx.lineTo : ctx.moveTo).call(ctx, X(p[0]), Y(p[7 + i], 0, 1)));
    ctx.stroke();
  }
  ctx.setLineDash([]);
}
