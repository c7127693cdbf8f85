// Profiler tools of the Scan view (issue 15): the live profile (Z against X in mm, from
// the preview messages' `profile`), the cross-section of a clicked column of the stripe
// image (GET /api/scans/{id}/cross-section) and the height map of an ended run with a
// section line and the deviation from the part's nominal surface (GET .../heightmap).

import { ACTIVE, api, fmt } from "./api.js";
import { niceTicks } from "./charts.js";

const FONT = "11px system-ui, -apple-system, 'Segoe UI', Roboto, sans-serif";
const AXIS = "#8b96a5";
const GRID = "rgba(139, 150, 165, 0.16)";
const OK = "#3fb950";
const GREY = "#6e7681";
const GHOST = "rgba(139, 150, 165, 0.35)";
const SAT = "#ff00c8";
const FIT = "#e2a03d";
const POLL_MS = 600;
const ZOOM_ROWS = 40; // rows shown each side of the peak when zoomed on the stripe

/** A canvas sized to its box (device pixels), its 2D context in CSS pixels. */
function prepare(canvas) {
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

function emptyText(ctx, w, h, text) {
  ctx.fillStyle = AXIS;
  ctx.textAlign = "center";
  ctx.textBaseline = "middle";
  ctx.fillText(text, w / 2, h / 2);
}

/** Axes with ticks over [x0, x1] x [y0, y1]; returns the data -> pixel maps. */
function axes(ctx, w, h, [x0, x1], [y0, y1], xLabel, yLabel) {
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

function span(values, minSpan) {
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

// ---------------------------------------------------------------------------- live profile

class ProfilePanel {
  constructor() {
    this.canvas = document.getElementById("profile-canvas");
    this.info = document.getElementById("profile-info");
    this.current = null;
    this.previous = null;
    new ResizeObserver(() => this.draw()).observe(this.canvas);
  }

  reset() {
    this.current = null;
    this.previous = null;
    this.canvas.dataset.points = "0";
    this.info.textContent = "waiting for frames";
    this.draw();
  }

  show(profile) {
    if (!profile) return;
    if (this.current && this.current.x_mm.length) this.previous = this.current;
    this.current = profile;
    const n = profile.x_mm.length;
    const valid = profile.valid.filter(Boolean).length;
    this.canvas.dataset.points = String(n);
    this.canvas.dataset.index = String(profile.index);
    const y = profile.y_mm === null ? "" : ` · y ${fmt(profile.y_mm, 2)} mm`;
    this.info.textContent = `#${profile.index} · ${n} points (${valid} valid)${y}`;
    this.draw();
  }

  draw() {
    const { ctx, w, h } = prepare(this.canvas);
    const cur = this.current, prev = this.previous;
    const all = [cur, prev].filter((p) => p && p.x_mm.length);
    if (!all.length) {
      emptyText(ctx, w, h, cur ? `frame #${cur.index}: no stripe centres` : "the profile of the latest frame appears here");
      return;
    }
    const xr = span(all.flatMap((p) => p.x_mm), 1);
    const zr = span(all.flatMap((p) => p.z_mm), 0.5);
    const { sx, sy } = axes(ctx, w, h, xr, zr, "X (mm)", "Z (mm)");
    if (prev && prev !== cur) {
      ctx.fillStyle = GHOST;
      for (let i = 0; i < prev.x_mm.length; i++) ctx.fillRect(sx(prev.x_mm[i]) - 1, sy(prev.z_mm[i]) - 1, 2, 2);
    }
    if (!cur) return;
    for (let i = 0; i < cur.x_mm.length; i++) {
      ctx.fillStyle = cur.valid[i] ? OK : GREY;
      ctx.fillRect(sx(cur.x_mm[i]) - 1.5, sy(cur.z_mm[i]) - 1.5, 3, 3);
    }
  }
}

// ---------------------------------------------------------------------------- cross-section

class CrossSectionPanel {
  constructor() {
    this.canvas = document.getElementById("xsec-canvas");
    this.info = document.getElementById("xsec-info");
    this.zoom = document.getElementById("xsec-zoom");
    this.zoom.addEventListener("change", () => this.draw());
    this.data = null;
    this.column = null;
    new ResizeObserver(() => this.draw()).observe(this.canvas);
  }

  reset() {
    this.data = null;
    this.canvas.dataset.rows = "0";
    this.info.textContent = this.column === null ? "click a column of the stripe image" : `column ${this.column}`;
    this.draw();
  }

  show(cs) {
    this.data = cs;
    const f = cs.fit;
    this.canvas.dataset.rows = String(cs.intensities.length);
    this.canvas.dataset.width = f ? String(f.gf_width_px) : "";
    this.canvas.dataset.source = cs.source;
    const asw = cs.frame_asw_px === null ? "–" : fmt(cs.frame_asw_px, 2);
    this.info.textContent = `column ${cs.column} · #${cs.index} · ` + (f
      ? `fit C* ${fmt(f.gf_width_px, 2)} px (σ ${fmt(f.sigma_px, 2)}) · BPNN ${fmt(f.bpnn_width_px, 2)} px · ASW ${asw} px`
      : `no stripe (peak ${cs.peak_dn} DN < ${cs.theta_g})`) + (cs.saturated_rows ? ` · ${cs.saturated_rows} saturated` : "");
    this.info.title = `frame ${cs.index} (${cs.source}); band ${cs.band_px[0]}–${cs.band_px[1]} px`;
    this.draw();
  }

  message(text) {
    this.info.textContent = text;
  }

  draw() {
    const { ctx, w, h } = prepare(this.canvas);
    const cs = this.data;
    if (!cs) {
      emptyText(ctx, w, h, "click the stripe image to see a column's intensity against row");
      return;
    }
    const f = cs.fit;
    const peak = f ? f.peak_row : cs.intensities.indexOf(cs.peak_dn);
    const zoomed = this.zoom.checked;
    const r0 = zoomed ? Math.max(0, peak - ZOOM_ROWS) : 0;
    const r1 = zoomed ? Math.min(cs.rows - 1, peak + ZOOM_ROWS) : cs.rows - 1;
    const { sx, sy } = axes(ctx, w, h, [r0, r1], [0, 270], "row (px)", "gray (DN)");
    ctx.setLineDash([5, 4]);
    ctx.strokeStyle = SAT;
    ctx.beginPath(); ctx.moveTo(sx(r0), sy(cs.saturation_dn)); ctx.lineTo(sx(r1), sy(cs.saturation_dn)); ctx.stroke();
    ctx.setLineDash([]);
    ctx.fillStyle = SAT;
    ctx.textAlign = "right";
    ctx.textBaseline = "bottom";
    ctx.fillText("saturation 255", sx(r1) - 2, sy(cs.saturation_dn) - 1);
    ctx.strokeStyle = "#c9d1d9";
    ctx.lineWidth = 1;
    ctx.beginPath();
    for (let r = r0; r <= r1; r++) {
      const x = sx(r), y = sy(cs.intensities[r]);
      if (r === r0) ctx.moveTo(x, y); else ctx.lineTo(x, y);
    }
    ctx.stroke();
    if (r1 - r0 <= 200) {
      for (let r = r0; r <= r1; r++) {
        ctx.fillStyle = cs.intensities[r] >= cs.saturation_dn ? SAT : "#c9d1d9";
        ctx.fillRect(sx(r) - 1.5, sy(cs.intensities[r]) - 1.5, 3, 3);
      }
    }
    if (f) this._drawFit(ctx, f, sx, sy, r0, r1);
  }

  _drawFit(ctx, f, sx, sy, r0, r1) {
    const [w0, w1] = f.window_rows;
    ctx.fillStyle = "rgba(78, 155, 214, 0.08)";
    ctx.fillRect(sx(Math.max(w0, r0)), sy(270), sx(Math.min(w1, r1)) - sx(Math.max(w0, r0)), sy(0) - sy(270));
    const g = (r) => f.background_dn + f.amplitude_dn * Math.exp(-0.5 * ((r - f.centre_row) / f.sigma_px) ** 2);
    ctx.strokeStyle = FIT;
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    const a = Math.max(r0, w0), b = Math.min(r1, w1);
    for (let k = 0; k <= 200; k++) {
      const r = a + ((b - a) * k) / 200;
      const y = sy(Math.min(g(r), 270));
      if (k === 0) ctx.moveTo(sx(r), y); else ctx.lineTo(sx(r), y);
    }
    ctx.stroke();
    // C* = 6 sigma, centred on the fitted centre, at the height of the background + A/2
    const half = f.gf_width_px / 2;
    const y = sy(Math.min(f.background_dn + f.amplitude_dn * 0.1, 250));
    ctx.beginPath();
    ctx.moveTo(sx(f.centre_row - half), y); ctx.lineTo(sx(f.centre_row + half), y);
    ctx.moveTo(sx(f.centre_row - half), y - 4); ctx.lineTo(sx(f.centre_row - half), y + 4);
    ctx.moveTo(sx(f.centre_row + half), y - 4); ctx.lineTo(sx(f.centre_row + half), y + 4);
    ctx.stroke();
    ctx.fillStyle = FIT;
    ctx.textAlign = "center";
    ctx.textBaseline = "bottom";
    ctx.fillText(`C* ${fmt(f.gf_width_px, 1)} px`, sx(f.centre_row), y - 4);
  }
}

// ---------------------------------------------------------------------------- height map

/** The cell index of coordinate v (mm) on an axis of n cells from v0; -1 off the map.
 * The far edge (v0 + n cells) belongs to the last cell, as the near one to the first. */
export function cellOf(v, v0, n, cell) {
  const k = Math.floor((v - v0) / cell);
  if (k === n && v - v0 <= n * cell + 1e-9) return n - 1;
  return k >= 0 && k < n ? k : -1;
}

function viridis(t) {
  const stops = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
  const x = Math.min(Math.max(t, 0), 1) * (stops.length - 1);
  const i = Math.min(Math.floor(x), stops.length - 2), u = x - i;
  return stops[i].map((c, k) => Math.round(c + (stops[i + 1][k] - c) * u));
}

function diverging(t) { // -1 blue .. 0 white .. +1 red
  const u = Math.min(Math.max(t, -1), 1);
  return u < 0 ? [Math.round(255 * (1 + u)), Math.round(255 * (1 + u)), 255]
    : [255, Math.round(255 * (1 - u)), Math.round(255 * (1 - u))];
}

class HeightMapCard {
  constructor() {
    this.card = document.getElementById("heightmap-card");
    this.canvas = document.getElementById("heightmap-canvas");
    this.section = document.getElementById("section-canvas");
    this.info = document.getElementById("heightmap-info");
    this.sectionInfo = document.getElementById("section-info");
    this.colour = document.getElementById("heightmap-colour");
    this.cursor = document.getElementById("heightmap-cursor");
    this.colour.addEventListener("change", () => this.draw());
    this.map = null;
    this.line = null;
    this.dragging = false;
    this.canvas.addEventListener("pointerdown", (ev) => this._pointer(ev, "down"));
    this.canvas.addEventListener("pointermove", (ev) => this._pointer(ev, "move"));
    this.canvas.addEventListener("pointerup", (ev) => this._pointer(ev, "up"));
    this.canvas.addEventListener("pointerleave", () => { if (this.map) this._readout(null, null); });
    new ResizeObserver(() => this.draw()).observe(this.canvas);
    new ResizeObserver(() => this._drawSection()).observe(this.section);
  }

  hide() {
    this.card.hidden = true;
    this.map = null;
  }

  async load(scan) {
    this.card.hidden = false;
    this.map = null;
    this.info.textContent = "loading the height map…";
    this.draw();
    let map;
    try {
      map = await api.get(`/api/scans/${encodeURIComponent(scan.id)}/heightmap`);
    } catch (err) {
      this.info.textContent = `no height map: ${err.message ?? err}`;
      return;
    }
    this.map = map;
    const midY = map.y0_mm + (map.ny * map.cell_mm) / 2;
    this.line = [[map.x0_mm, midY], [map.x0_mm + map.nx * map.cell_mm, midY]];
    const dev = this.colour.querySelector('option[value="deviation"]');
    dev.disabled = !map.truth;
    if (!map.truth && this.colour.value === "deviation") this.colour.value = "height";
    this.canvas.dataset.cells = String(map.nx * map.ny);
    this.info.textContent = `${map.nx} × ${map.ny} cells of ${fmt(map.cell_mm, 2)} mm · ${map.points} points`
      + (map.deviation_rmse_mm !== null ? ` · deviation from nominal RMS ${fmt(map.deviation_rmse_mm * 1000, 0)} µm` : "");
    this.draw();
  }

  _grid() {
    const m = this.map;
    if (this.colour.value === "deviation" && m.deviation_mm) {
      const lim = Math.max(3 * (m.deviation_rmse_mm ?? 0), 0.01);
      return { g: m.deviation_mm, lo: -lim, hi: lim, unit: "deviation (mm)", ramp: (v) => diverging(v / lim) };
    }
    const [lo, hi] = m.z_range_mm;
    return { g: m.z_mm, lo, hi, unit: "height Z (mm)", ramp: (v) => viridis((v - lo) / (hi - lo || 1)) };
  }

  /** Where the map lies in the canvas: origin, pixels per mm (y grows downwards), room
   * for its mm axes on the left and below and for the colour scale on the right. */
  _layout(w, h) {
    const m = this.map;
    const bar = 56, left = 46, top = 6, bottom = 30;
    const sw = m.nx * m.cell_mm, sh = m.ny * m.cell_mm;
    const s = Math.max(Math.min((w - left - bar - 8) / sw, (h - top - bottom) / sh), 1e-6);
    return { ox: left, oy: top, s, sw, sh, bar };
  }

  /** The map's mm axes: x ticks below it, y ticks on its left (part frame, mm); their
   * values and places (CSS px) in data-ticks. */
  _drawAxes(ctx, L) {
    const m = this.map;
    const x1 = m.x0_mm + L.sw, y1 = m.y0_mm + L.sh;
    const right = L.ox + L.sw * L.s, bottom = L.oy + L.sh * L.s;
    const xt = niceTicks(m.x0_mm, x1, Math.max(2, Math.floor((L.sw * L.s) / 60)))
      .filter((v) => v >= m.x0_mm - 1e-9 && v <= x1 + 1e-9);
    const yt = niceTicks(m.y0_mm, y1, Math.max(2, Math.floor((L.sh * L.s) / 36)))
      .filter((v) => v >= m.y0_mm - 1e-9 && v <= y1 + 1e-9);
    const digits = (t) => Math.min(t.decimals ?? 0, 2);
    ctx.strokeStyle = AXIS;
    ctx.fillStyle = AXIS;
    ctx.lineWidth = 1;
    ctx.strokeRect(L.ox - 0.5, L.oy - 0.5, L.sw * L.s + 1, L.sh * L.s + 1);
    const ticks = { x: [], y: [] };
    ctx.textAlign = "center";
    ctx.textBaseline = "top";
    for (const v of xt) {
      const px = L.ox + (v - m.x0_mm) * L.s;
      ctx.beginPath(); ctx.moveTo(px, bottom); ctx.lineTo(px, bottom + 4); ctx.stroke();
      ctx.fillText(v.toFixed(digits(xt)), px, bottom + 5);
      ticks.x.push({ mm: v, px: Math.round(px * 10) / 10 });
    }
    ctx.textAlign = "right";
    ctx.textBaseline = "middle";
    for (const v of yt) {
      const py = L.oy + (v - m.y0_mm) * L.s;
      ctx.beginPath(); ctx.moveTo(L.ox - 4, py); ctx.lineTo(L.ox, py); ctx.stroke();
      ctx.fillText(v.toFixed(digits(yt)), L.ox - 6, py);
      ticks.y.push({ mm: v, px: Math.round(py * 10) / 10 });
    }
    ctx.textAlign = "right";
    ctx.textBaseline = "bottom";
    ctx.fillText("x (mm)", right, bottom + 30);
    ctx.save();
    ctx.translate(10, L.oy + (L.sh * L.s) / 2);
    ctx.rotate(-Math.PI / 2);
    ctx.textAlign = "center";
    ctx.textBaseline = "middle";
    ctx.fillText("y (mm)", 0, 0);
    ctx.restore();
    Object.assign(this.canvas.dataset, { ticks: JSON.stringify(ticks), ox: String(L.ox),
      oy: String(L.oy), s: String(L.s) });
  }

  /** x, y (mm, part frame) and the map's height there under the mouse; null clears. */
  _readout(x, y) {
    const out = this.cursor;
    if (x === null) {
      out.textContent = "";
      Object.assign(out.dataset, { x: "", y: "", z: "" });
      return;
    }
    const m = this.map;
    const i = cellOf(y, m.y0_mm, m.ny, m.cell_mm), j = cellOf(x, m.x0_mm, m.nx, m.cell_mm);
    const z = i < 0 || j < 0 ? null : m.z_mm[i][j];
    const dev = z !== null && m.deviation_mm && this.colour.value === "deviation" ? m.deviation_mm[i][j] : null;
    out.textContent = `x ${fmt(x, 2)}  y ${fmt(y, 2)}  z ${z === null ? "–" : fmt(z, 3)} mm`
      + (dev === null ? "" : `  Δ ${fmt(dev * 1000, 0)} µm`);
    Object.assign(out.dataset, { x: x.toFixed(3), y: y.toFixed(3), z: z === null ? "" : z.toFixed(4) });
  }

  draw() {
    const { ctx, w, h } = prepare(this.canvas);
    const m = this.map;
    if (!m) {
      emptyText(ctx, w, h, "the height map of the run appears here");
      this._drawSection();
      return;
    }
    const { g, lo, hi, unit, ramp } = this._grid();
    const img = new ImageData(m.nx, m.ny);
    for (let i = 0; i < m.ny; i++) {
      for (let j = 0; j < m.nx; j++) {
        const v = g[i][j], k = 4 * (i * m.nx + j);
        if (v === null) { img.data[k + 3] = 0; continue; }
        const [r, gg, b] = ramp(v);
        img.data[k] = r; img.data[k + 1] = gg; img.data[k + 2] = b; img.data[k + 3] = 255;
      }
    }
    const off = document.createElement("canvas");
    off.width = m.nx; off.height = m.ny;
    off.getContext("2d").putImageData(img, 0, 0);
    const L = this._layout(w, h);
    ctx.imageSmoothingEnabled = false;
    ctx.fillStyle = "#0b0e12";
    ctx.fillRect(L.ox, L.oy, L.sw * L.s, L.sh * L.s);
    ctx.drawImage(off, L.ox, L.oy, L.sw * L.s, L.sh * L.s);
    this._drawScale(ctx, L, w, h, lo, hi, unit, ramp);
    this._drawAxes(ctx, L);
    if (this.line) {
      const p = this.line.map(([x, y]) => [L.ox + (x - m.x0_mm) * L.s, L.oy + (y - m.y0_mm) * L.s]);
      ctx.strokeStyle = "#fff"; ctx.lineWidth = 2;
      ctx.beginPath(); ctx.moveTo(...p[0]); ctx.lineTo(...p[1]); ctx.stroke();
      ctx.fillStyle = "#fff";
      for (const q of p) ctx.fillRect(q[0] - 3, q[1] - 3, 6, 6);
    }
    this._drawSection();
  }

  _drawScale(ctx, L, w, h, lo, hi, unit, ramp) {
    const x = w - L.bar + 6, top = 14, bottom = h - 14;
    for (let y = top; y <= bottom; y++) {
      const [r, g, b] = ramp(hi - ((y - top) / (bottom - top)) * (hi - lo));
      ctx.fillStyle = `rgb(${r},${g},${b})`;
      ctx.fillRect(x, y, 10, 1);
    }
    ctx.fillStyle = AXIS;
    ctx.textAlign = "left";
    ctx.textBaseline = "middle";
    ctx.fillText(fmt(hi, 2), x + 13, top);
    ctx.fillText(fmt(lo, 2), x + 13, bottom);
    ctx.save();
    ctx.translate(x + 26, (top + bottom) / 2);
    ctx.rotate(-Math.PI / 2);
    ctx.textAlign = "center";
    ctx.fillText(unit, 0, 0);
    ctx.restore();
  }

  _pointer(ev, kind) {
    if (!this.map) return;
    const rect = this.canvas.getBoundingClientRect();
    const L = this._layout(rect.width, rect.height);
    const m = this.map;
    const x = Math.min(Math.max(m.x0_mm + (ev.clientX - rect.left - L.ox) / L.s, m.x0_mm), m.x0_mm + L.sw);
    const y = Math.min(Math.max(m.y0_mm + (ev.clientY - rect.top - L.oy) / L.s, m.y0_mm), m.y0_mm + L.sh);
    this._readout(x, y);
    if (kind === "down") {
      this.dragging = true;
      this.canvas.setPointerCapture?.(ev.pointerId);
      this.line = [[x, y], [x, y]];
    } else if (this.dragging) {
      this.line[1] = [x, y];
      if (kind === "up") {
        this.dragging = false;
        if (Math.hypot(this.line[1][0] - this.line[0][0], this.line[1][1] - this.line[0][1]) < m.cell_mm) {
          this.line = [[m.x0_mm, y], [m.x0_mm + L.sw, y]]; // a click: the section across x there
        }
      }
    } else {
      return;
    }
    this.draw();
  }

  /** Heights along the section line: nearest cell, every half cell. */
  sample() {
    const m = this.map, [[xa, ya], [xb, yb]] = this.line;
    const len = Math.hypot(xb - xa, yb - ya);
    const n = Math.max(2, Math.min(600, Math.ceil((2 * len) / m.cell_mm)));
    const out = { d: [], z: [], nominal: [] };
    for (let k = 0; k < n; k++) {
      const t = k / (n - 1);
      const j = cellOf(xa + t * (xb - xa), m.x0_mm, m.nx, m.cell_mm);
      const i = cellOf(ya + t * (yb - ya), m.y0_mm, m.ny, m.cell_mm);
      const inside = i >= 0 && j >= 0; // a line on the far edge: the last cells
      out.d.push(t * len);
      out.z.push(inside ? m.z_mm[i][j] : null);
      out.nominal.push(inside && m.nominal_z_mm ? m.nominal_z_mm[i][j] : null);
    }
    return { ...out, len };
  }

  _drawSection() {
    const { ctx, w, h } = prepare(this.section);
    if (!this.map || !this.line) {
      emptyText(ctx, w, h, "drag a line on the height map: its profile appears here");
      this.section.dataset.samples = "0";
      return;
    }
    const s = this.sample();
    const zr = span([...s.z, ...s.nominal], 0.5);
    const measured = s.z.filter((v) => v !== null).length;
    this.section.dataset.samples = String(measured);
    const [[xa, ya], [xb, yb]] = this.line;
    this.sectionInfo.textContent = `(${fmt(xa, 1)}, ${fmt(ya, 1)}) → (${fmt(xb, 1)}, ${fmt(yb, 1)}) mm · ${fmt(s.len, 1)} mm · ${measured} samples`;
    if (!zr) {
      emptyText(ctx, w, h, "no points along this line");
      return;
    }
    const { sx, sy } = axes(ctx, w, h, [0, Math.max(s.len, 1e-3)], zr, "distance along the line (mm)", "Z (mm)");
    const trace = (ys, color, dash) => {
      ctx.strokeStyle = color; ctx.lineWidth = 1.5; ctx.setLineDash(dash);
      ctx.beginPath();
      let pen = false;
      ys.forEach((v, k) => {
        if (v === null) { pen = false; return; }
        if (pen) ctx.lineTo(sx(s.d[k]), sy(v)); else ctx.moveTo(sx(s.d[k]), sy(v));
        pen = true;
      });
      ctx.stroke();
      ctx.setLineDash([]);
    };
    if (this.map.nominal_z_mm) trace(s.nominal, GHOST, [5, 4]);
    trace(s.z, "#4e9bd6", []);
  }
}

// ---------------------------------------------------------------------------- the three

export class Profiler {
  /** @param {{live: import("./live.js").LiveView}} opts */
  constructor({ live }) {
    this.live = live;
    this.profileView = new ProfilePanel();
    this.xsec = new CrossSectionPanel();
    this.heightmap = new HeightMapCard();
    this.scan = null;
    this.timer = null;
    this.inflight = false;
    this.imageColumns = null;
    document.getElementById("preview-canvas").addEventListener("click", (ev) => this._pick(ev));
  }

  /** The run the Scan view shows (LiveView's onChange). */
  setScan(scan) {
    const changed = !this.scan || !scan || this.scan.id !== scan.id;
    const wasActive = this.scan && ACTIVE.has(this.scan.status);
    this.scan = scan;
    if (changed) {
      this.profileView.reset();
      this.xsec.reset();
      this.heightmap.hide();
    }
    const active = scan && ACTIVE.has(scan.status);
    if (scan && !active && (changed || wasActive)) {
      if (scan.points > 0) this.heightmap.load(scan);
      else this.heightmap.hide();
      if (this.xsec.column !== null) this._fetch();
    }
    this._schedule();
  }

  /** A preview message of the live run (LiveView's onPreview). */
  onPreview(msg) {
    if (!msg.profile) return;
    this.imageColumns = msg.profile.image_columns;
    this.profileView.show(msg.profile);
  }

  _pick(ev) {
    const box = this.live.previewBox;
    if (!box || !this.scan) return;
    const rect = ev.currentTarget.getBoundingClientRect();
    const jx = (ev.clientX - rect.left - box.x0) / box.scale; // JPEG pixels
    if (jx < 0 || jx > box.width) return;
    const full = this.imageColumns ?? 2 * box.width;
    this.xsec.column = Math.min(full - 1, Math.max(0, Math.round((jx * full) / box.width - 0.5)));
    this.xsec.message(`column ${this.xsec.column}: loading…`);
    this._fetch();
    this._schedule();
  }

  _schedule() {
    const want = this.scan && ACTIVE.has(this.scan.status) && this.xsec.column !== null;
    if (want && !this.timer) this.timer = setInterval(() => this._fetch(), POLL_MS);
    if (!want && this.timer) {
      clearInterval(this.timer);
      this.timer = null;
    }
  }

  async _fetch() {
    if (!this.scan || this.xsec.column === null || this.inflight) return;
    if (document.getElementById("view-scan").hidden) return;
    const id = this.scan.id, column = this.xsec.column;
    this.inflight = true;
    try {
      const cs = await api.get(`/api/scans/${encodeURIComponent(id)}/cross-section?column=${column}`);
      if (this.scan?.id === id && this.xsec.column === column) this.xsec.show(cs);
    } catch (err) {
      if (this.scan?.id === id) this.xsec.message(`column ${column}: ${err.message ?? err}`);
    } finally {
      this.inflight = false;
    }
  }
}
