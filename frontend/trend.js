// A measured value over a job's runs with its nominal and limits (Inspect's chosen
// value, History's every value of a job).

import { fmt } from "./api.js";

/** The limits [nominal + lower, nominal, nominal + upper] of one value of a job's tool;
 * [] without a nominal or a tolerance for it. */
export function limitsOf(job, name, value) {
  const tool = (job.tools || []).find((x) => x.name === name) || {};
  const nominal = (tool.nominal || {})[value];
  const tol = (tool.tolerance || {})[value];
  return nominal === undefined || !tol ? [] : [nominal + tol[0], nominal, nominal + tol[1]];
}

/** The value `name.value` of each measured run (null where that run has none). */
export function seriesOf(runs, name, value) {
  return runs.map((r) => {
    const found = r.tools.find((t) => t.name === name);
    return found && value in found.values ? found.values[value] : null;
  });
}

/** Every `tool|value` key the runs measured, in the order first seen. */
export function valueKeys(runs) {
  const keys = [];
  for (const r of runs) {
    for (const t of r.tools) for (const k of Object.keys(t.values)) keys.push(`${t.name}|${k}`);
  }
  return [...new Set(keys)];
}

/** Draw ys (one per run, null: not measured) with the limits: the nominal dashed gray,
 * the limits red, a point outside them red. The canvas keeps `data-points` (values
 * drawn) and `data-limits` (lower, nominal, upper) for the tests. */
export function drawTrend(canvas, ys, limits, title = "") {
  const ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const shown = ys.filter((y) => y !== null);
  canvas.dataset.points = String(shown.length);
  canvas.dataset.limits = limits.join(",");
  const all = [...shown, ...limits];
  if (!all.length) return;
  let lo = Math.min(...all);
  let hi = Math.max(...all);
  const pad = (hi - lo) * 0.15 || Math.abs(hi) * 0.01 || 1;
  lo -= pad;
  hi += pad;
  const H = canvas.height;
  const W = canvas.width;
  const py = (y) => H - 8 - (y - lo) / (hi - lo) * (H - 16);
  const px = (i) => 30 + i * (W - 60) / Math.max(ys.length - 1, 1);
  limits.forEach((y, i) => {
    ctx.strokeStyle = i === 1 ? "#9e9e9e" : "#ef5350";
    ctx.setLineDash(i === 1 ? [4, 4] : []);
    ctx.beginPath();
    ctx.moveTo(0, py(y));
    ctx.lineTo(W, py(y));
    ctx.stroke();
  });
  ctx.setLineDash([]);
  ctx.strokeStyle = "#4fc3f7";
  ctx.beginPath();
  ys.forEach((y, i) => {
    if (y !== null) ctx.lineTo(px(i), py(y));
  });
  ctx.stroke();
  const out = (y) => limits.length && (y < limits[0] || y > limits[2]);
  ys.forEach((y, i) => {
    if (y === null) return;
    ctx.fillStyle = out(y) ? "#ef5350" : "#4fc3f7";
    ctx.fillRect(px(i) - 3, py(y) - 3, 6, 6);
  });
  ctx.fillStyle = "#ccc";
  ctx.font = "11px sans-serif";
  ctx.fillText(`${fmt(hi, 4)}`, 2, 12);
  ctx.fillText(`${fmt(lo, 4)}`, 2, H - 2);
  if (title) ctx.fillText(title, W / 2 - ctx.measureText(title).width / 2, 12);
}
