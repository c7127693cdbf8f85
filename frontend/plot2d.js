// Shared drawing of the Scan view's 2D plots (profiler.js, heightmap.js): a canvas
// sized to its box, an empty-plot text, axes with nice ticks, a padded value span.

import { niceTicks } from "./charts.js";

export const FONT = "11px system-ui, -apple-system, 'Segoe UI', Roboto, sans-serif";
export const AXIS = "#8b96a5";
export const GRID = "rgba(139, 150, 165, 0.16)";
export const GHOST = "rgba(139, 150, 165, 0.35)";

/** A canvas sized to its box (device pixels), its 2D context in CSS pixels. */
export function prepare(canvas) {
  const dpr = window.devicePixelRatio || 1;
  const w = Math.max(canvas.clientWidth, 10);
  const h = Math.max(canvas.clientHeight, 10);
  if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(h * dpr)) {
    canvas.width = Math.round(w * dpr);
    canvas.height = Math.round(h * dpr);
  }
  const ctx = canvas.getContext("2d");
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.clearRect(0, 0, w, h);
  ctx.font = FONT;
  return { ctx, w, h };
}

export function emptyText(ctx, w, h, text) {
  ctx.fillStyle = AXIS;
  ctx.textAlign = "center";
  ctx.textBaseline = "middle";
  ctx.fillText(text, w / 2, h / 2);
}

/** Axes with ticks over [x0, x1] x [y0, y1]; returns the data -> pixel maps. */
export function axes(ctx, w, h, [x0, x1], [y0, y1], xLabel, yLabel) {
  const pad = { l: 46, r: 10, t: 8, b: 30 };
  const sx = (x) => pad.l + ((x - x0) / (x1 - x0 || 1)) * (w - pad.l - pad.r);
  const sy = (y) => h - pad.b - ((y - y0) / (y1 - y0 || 1)) * (h - pad.t - pad.b);
  ctx.strokeStyle = GRID;
  ctx.fillStyle = AXIS;
  ctx.lineWidth = 1;
  const xt = niceTicks(x0, x1, 6);
  ctx.textAlign = "center";
  ctx.textBaseline = "top";
  for (const v of xt) {
    if (v < x0 || v > x1) continue;
    ctx.beginPath(); ctx.moveTo(sx(v), pad.t); ctx.lineTo(sx(v), h - pad.b); ctx.stroke();
    ctx.fillText(v.toFixed(xt.decimals), sx(v), h - pad.b + 3);
  }
  const yt = niceTicks(y0, y1, 4);
  ctx.textAlign = "right";
  ctx.textBaseline = "middle";
  for (const v of yt) {
    if (v < y0 || v > y1) continue;
    ctx.beginPath(); ctx.moveTo(pad.l, sy(v)); ctx.lineTo(w - pad.r, sy(v)); ctx.stroke();
    ctx.fillText(v.toFixed(yt.decimals), pad.l - 4, sy(v));
  }
  ctx.textAlign = "center";
  ctx.textBaseline = "bottom";
  ctx.fillText(xLabel, (pad.l + w - pad.r) / 2, h);
  ctx.save();
  ctx.translate(10, (pad.t + h - pad.b) / 2);
  ctx.rotate(-Math.PI / 2);
  ctx.textBaseline = "middle";
  ctx.fillText(yLabel, 0, 0);
  ctx.restore();
  return { sx, sy, pad };
}

export function span(values, minSpan) {
  const v = values.filter((x) => x !== null && Number.isFinite(x));
  if (!v.length) return null;
  let lo = Math.min(...v), hi = Math.max(...v);
  if (hi - lo < minSpan) {
    const m = (lo + hi) / 2;
    lo = m - minSpan / 2; hi = m + minSpan / 2;
  }
  const margin = (hi - lo) * 0.06;
  return [lo - margin, hi + margin];
}
