// The height map of an ended run (GET /api/scans/{id}/heightmap) in the Scan view:
// coloured by height or by deviation from the nominal surface, with mm axes, the reading
// under the mouse (x, y, z) and a section line dragged on it (to its edges), whose
// profile is drawn below it.

import { api, fmt } from "./api.js";
import { niceTicks } from "./charts.js";
import { AXIS, GHOST, axes, emptyText, prepare, span } from "./plot2d.js";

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

export class HeightMapCard {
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
