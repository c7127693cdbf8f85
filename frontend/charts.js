// Small canvas charts: a line/scatter chart with shaded bands and a bar chart.
// No dependencies. Both redraw on resize and coalesce redraws to one per animation frame.

const FONT = "11px system-ui, -apple-system, 'Segoe UI', Roboto, sans-serif";
const AXIS = "#8b96a5";
const GRID = "rgba(139, 150, 165, 0.16)";
const TEXT = "#c9d1d9";

/**
 * "Nice" tick values covering [lo, hi] with about `count` ticks (1, 2, 2.5 or 5 times a
 * power of ten apart; whole numbers only when `integer`). The array carries the
 * decimals its labels need as `.decimals`.
 */
export function niceTicks(lo, hi, count = 5, integer = false) {
  if (!Number.isFinite(lo) || !Number.isFinite(hi)) return [];
  if (hi <= lo) hi = lo + 1;
  const raw = (hi - lo) / Math.max(count, 1);
  const mag = 10 ** Math.floor(Math.log10(raw));
  let step = [1, 2, 2.5, 5, 10].map((m) => m * mag).find((s) => s >= raw) ?? 10 * mag;
  if (integer) step = Math.max(1, Math.round(step));
  const ticks = [];
  const first = Math.ceil(lo / step - 1e-9);
  for (let k = first; k * step <= hi + step * 1e-9; k++) {
    const v = k * step;
    ticks.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  }
  // Enough decimals to tell neighbouring ticks apart (2.5 x 10^k needs one more).
  const mantissa = step / 10 ** Math.floor(Math.log10(step) + 1e-9);
  ticks.decimals = Math.max(0, -Math.floor(Math.log10(step) + 1e-9) + (Math.abs(mantissa - 2.5) < 1e-6 ? 1 : 0));
  return ticks;
}

function formatTick(v, decimals = null) {
  const a = Math.abs(v);
  if (a >= 10000 && (decimals === null || decimals === 0)) return `${(v / 1000).toFixed(a % 1000 === 0 ? 0 : 1)}k`;
  if (decimals !== null) return v.toFixed(decimals);
  if (a >= 100 || Number.isInteger(v)) return v.toFixed(0);
  if (a >= 1) return v.toFixed(1);
  return v.toFixed(2);
}

class CanvasChart {
  constructor(canvas) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this._pending = false;
    this._observer = new ResizeObserver(() => this.render());
    this._observer.observe(canvas);
  }

  /** Schedule a redraw (at most one per animation frame). */
  render() {
    if (this._pending) return;
    this._pending = true;
    requestAnimationFrame(() => {
      this._pending = false;
      this._draw();
    });
  }

  /** Size the backing store to the element; returns [width, height] in CSS px. */
  _prepare() {
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(this.canvas.clientWidth, 10);
    const h = Math.max(this.canvas.clientHeight, 10);
    this.canvas.dataset.drawnWidth = String(w); // the width last drawn at (tests wait on it)
    if (this.canvas.width !== Math.round(w * dpr) || this.canvas.height !== Math.round(h * dpr)) {
      this.canvas.width = Math.round(w * dpr);
      this.canvas.height = Math.round(h * dpr);
    }
    const ctx = this.ctx;
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, w, h);
    ctx.font = FONT;
    return [w, h];
  }
}

/**
 * Line chart over x (frame index, stage position, ...).
 *
 * series: [{name, color, xs: number[], ys: (number|null)[], line?: bool, dots?: bool,
 *           dotColors?: string[], width?: number}]
 * bands: [{from, to, color, label?}] horizontal shaded ranges in y units
 * markers: {xs: number[], colors: string[]} a strip of ticks along the bottom
 */
export class LineChart extends CanvasChart {
  constructor(canvas, options = {}) {
    super(canvas);
    this.options = {
      xLabel: "", yLabel: "", yMin: null, yMax: null, yMinSpan: 1, legend: true, xInteger: false,
      ...options,
    };
    this.series = [];
    this.bands = options.bands ?? [];
    this.markers = null;
    this.emptyText = options.emptyText ?? "no data yet";
  }

  setSeries(series) {
    this.series = series;
    this.render();
  }

  setBands(bands) {
    this.bands = bands;
    this.render();
  }

  setMarkers(markers) {
    this.markers = markers;
    this.render();
  }

  _range() {
    let xLo = Infinity, xHi = -Infinity, yLo = Infinity, yHi = -Infinity;
    for (const s of this.series) {
      for (let i = 0; i < s.xs.length; i++) {
        const x = s.xs[i], y = s.ys[i];
        if (x < xLo) xLo = x;
        if (x > xHi) xHi = x;
        if (y === null || y === undefined || !Number.isFinite(y)) continue;
        if (y < yLo) yLo = y;
        if (y > yHi) yHi = y;
      }
    }
    for (const b of this.bands) {
      yLo = Math.min(yLo, b.from);
      yHi = Math.max(yHi, b.to);
    }
    if (!Number.isFinite(xLo)) { xLo = 0; xHi = 1; }
    if (xHi <= xLo) xHi = xLo + 1;
    if (this.options.yMin !== null) yLo = this.options.yMin;
    if (this.options.yMax !== null) yHi = Math.max(this.options.yMax, yHi);
    if (!Number.isFinite(yLo)) { yLo = 0; yHi = 1; }
    if (yHi - yLo < this.options.yMinSpan) {
      const mid = (yHi + yLo) / 2;
      yLo = this.options.yMin !== null ? yLo : mid - this.options.yMinSpan / 2;
      yHi = yLo + this.options.yMinSpan;
    }
    const pad = this.options.yMax === null ? (yHi - yLo) * 0.06 : 0;
    return [xLo, xHi, this.options.yMin !== null ? yLo : yLo - pad, yHi + pad];
  }

  _draw() {
    const [w, h] = this._prepare();
    const ctx = this.ctx;
    const hasData = this.series.some((s) => s.xs.length > 0);
    const [xLo, xHi, yLo, yHi] = this._range();
    const left = 52, right = 10;
    const legend = this.options.legend ? legendRows(ctx, this.series, left, w - right) : [];
    const top = this.options.legend ? 8 + LEGEND_ROW * Math.max(legend.length, 1) : 8;
    const stripH = this.markers ? 6 : 0;
    const bottom = 30 + stripH;
    const pw = w - left - right, ph = h - top - bottom;
    if (pw <= 10 || ph <= 10) return;
    const X = (x) => left + ((x - xLo) / (xHi - xLo)) * pw;
    const Y = (y) => top + ph - ((y - yLo) / (yHi - yLo)) * ph;

    // Bands.
    for (const b of this.bands) {
      const y0 = Y(Math.min(Math.max(b.to, yLo), yHi));
      const y1 = Y(Math.max(Math.min(b.from, yHi), yLo));
      ctx.fillStyle = b.color;
      ctx.fillRect(left, y0, pw, y1 - y0);
      if (b.label) {
        ctx.fillStyle = TEXT;
        ctx.globalAlpha = 0.7;
        ctx.textAlign = "right";
        ctx.textBaseline = "top";
        ctx.fillText(b.label, left + pw - 4, y0 + 2);
        ctx.globalAlpha = 1;
      }
    }

    // Grid and axes.
    ctx.strokeStyle = GRID;
    ctx.lineWidth = 1;
    ctx.fillStyle = AXIS;
    ctx.textAlign = "right";
    ctx.textBaseline = "middle";
    const yTicks = niceTicks(yLo, yHi, Math.max(2, Math.floor(ph / 28)));
    for (const t of yTicks) {
      const y = Math.round(Y(t)) + 0.5;
      ctx.beginPath(); ctx.moveTo(left, y); ctx.lineTo(left + pw, y); ctx.stroke();
      ctx.fillText(formatTick(t, yTicks.decimals), left - 5, y);
    }
    ctx.textAlign = "center";
    ctx.textBaseline = "top";
    const xTicks = niceTicks(xLo, xHi, Math.max(2, Math.floor(pw / 70)), this.options.xInteger);
    for (const t of xTicks) {
      const x = Math.round(X(t)) + 0.5;
      ctx.beginPath(); ctx.moveTo(x, top); ctx.lineTo(x, top + ph); ctx.stroke();
      ctx.fillText(formatTick(t, xTicks.decimals), x, top + ph + stripH + 4);
    }
    ctx.strokeStyle = AXIS;
    ctx.strokeRect(left + 0.5, top + 0.5, pw, ph);
    ctx.fillStyle = AXIS;
    ctx.fillText(this.options.xLabel, left + pw / 2, h - 13);
    ctx.save();
    ctx.translate(10, top + ph / 2);
    ctx.rotate(-Math.PI / 2);
    ctx.textBaseline = "middle";
    ctx.fillText(this.options.yLabel, 0, 0);
    ctx.restore();

    if (!hasData) {
      ctx.fillStyle = AXIS;
      ctx.textAlign = "center";
      ctx.textBaseline = "middle";
      ctx.fillText(this.emptyText, left + pw / 2, top + ph / 2);
    }

    // Series.
    ctx.save();
    ctx.beginPath();
    ctx.rect(left, top, pw, ph);
    ctx.clip();
    for (const s of this.series) {
      if (s.line !== false) {
        ctx.strokeStyle = s.color;
        ctx.lineWidth = s.width ?? 1.5;
        ctx.beginPath();
        let open = false;
        for (let i = 0; i < s.xs.length; i++) {
          const y = s.ys[i];
          if (y === null || y === undefined || !Number.isFinite(y)) { open = false; continue; }
          if (open) ctx.lineTo(X(s.xs[i]), Y(y));
          else { ctx.moveTo(X(s.xs[i]), Y(y)); open = true; }
        }
        ctx.stroke();
      }
      if (s.dots) {
        const r = s.xs.length > 400 ? 1.2 : 2;
        for (let i = 0; i < s.xs.length; i++) {
          const y = s.ys[i];
          if (y === null || y === undefined || !Number.isFinite(y)) continue;
          ctx.fillStyle = s.dotColors ? s.dotColors[i] : s.color;
          ctx.fillRect(X(s.xs[i]) - r, Y(y) - r, 2 * r, 2 * r);
        }
      }
    }
    ctx.restore();

    // Marker strip.
    if (this.markers) {
      const y = top + ph + 1;
      const mw = Math.max(1, Math.min(4, pw / Math.max(this.markers.xs.length, 1)));
      for (let i = 0; i < this.markers.xs.length; i++) {
        ctx.fillStyle = this.markers.colors[i];
        ctx.fillRect(X(this.markers.xs[i]) - mw / 2, y, mw, stripH);
      }
    }

    // Legend: every series, in as many rows as it takes.
    if (this.options.legend) {
      ctx.textAlign = "left";
      ctx.textBaseline = "middle";
      legend.forEach((row, r) => row.forEach(({ x, text, color }) => {
        const y = 4 + LEGEND_ROW * r + LEGEND_ROW / 2;
        ctx.fillStyle = color;
        ctx.fillRect(x, y - 3, 10, 6);
        ctx.fillStyle = TEXT;
        ctx.fillText(text, x + 14, y);
      }));
      this.canvas.dataset.legend = String(legend.flat().length);
      this.canvas.dataset.legendRows = String(legend.length);
    }
  }
}

const LEGEND_ROW = 14; // px per legend row

/** The legend's rows: [{x, text, color}] per row, each name cut to half the width at
 * most, wrapped within [x0, x1]. */
function legendRows(ctx, series, x0, x1) {
  ctx.font = FONT;
  const rows = [];
  let row = [];
  let x = x0;
  for (const s of series) {
    if (!s.name) continue;
    const text = truncate(ctx, s.name, Math.max((x1 - x0) / 2 - 24, 40));
    const width = 14 + ctx.measureText(text).width;
    if (row.length && x + width > x1) {
      rows.push(row);
      row = [];
      x = x0;
    }
    row.push({ x, text, color: s.color });
    x += width + 10;
  }
  if (row.length) rows.push(row);
  return rows;
}

/**
 * Bar chart: one bar per item.
 *
 * items: [{label, value: number|null, color}]
 */
export class BarChart extends CanvasChart {
  constructor(canvas, options = {}) {
    super(canvas);
    this.options = { title: "", yMax: null, integer: false, format: (v) => formatTick(v), ...options };
    this.items = [];
  }

  setItems(items) {
    this.items = items;
    this.render();
  }

  _draw() {
    const [w, h] = this._prepare();
    const ctx = this.ctx;
    const left = 40, right = 8, top = 30, bottom = 20;
    const pw = w - left - right, ph = h - top - bottom;
    if (pw <= 10 || ph <= 10) return;
    ctx.fillStyle = TEXT;
    ctx.textAlign = "left";
    ctx.textBaseline = "middle";
    ctx.font = `600 ${FONT}`;
    ctx.fillText(this.options.title, 4, 10);
    ctx.font = FONT;
    const values = this.items.map((it) => it.value).filter((v) => v !== null && Number.isFinite(v));
    let yHi = this.options.yMax ?? Math.max(...values, 0);
    if (!(yHi > 0)) yHi = 1;
    if (this.options.yMax === null) yHi *= 1.12;
    const n = Math.max(this.items.length, 1);
    const slot = pw / n;
    const texts = this.items.map((it) => (it.value === null || !Number.isFinite(it.value) ? "n/a" : this.options.format(it.value)));
    // Values side by side when each fits its slot, else turned upright over the bar
    // (the bars then leave room above them for the longest).
    const upright = texts.some((t) => ctx.measureText(t).width > slot - 3);
    const room = upright ? Math.max(...texts.map((t) => ctx.measureText(t).width)) + 4 : 0;
    const Y = (v) => top + ph - (v / yHi) * (ph - room);
    ctx.strokeStyle = GRID;
    ctx.fillStyle = AXIS;
    ctx.textAlign = "right";
    const ticks = niceTicks(0, yHi, Math.max(2, Math.floor(ph / 26)), this.options.integer);
    for (const t of ticks) {
      const y = Math.round(Y(t)) + 0.5;
      ctx.beginPath(); ctx.moveTo(left, y); ctx.lineTo(left + pw, y); ctx.stroke();
      ctx.fillText(formatTick(t, ticks.decimals), left - 4, y);
    }
    ctx.strokeStyle = AXIS;
    ctx.beginPath(); ctx.moveTo(left, top + ph + 0.5); ctx.lineTo(left + pw, top + ph + 0.5); ctx.stroke();
    const bw = Math.min(slot * 0.62, 56);
    const names = barNames(ctx, this.items, slot - 4);
    const boxes = [];
    ctx.textAlign = "center";
    this.items.forEach((it, i) => {
      const cx = left + slot * (i + 0.5);
      ctx.textBaseline = "top";
      ctx.fillStyle = AXIS;
      ctx.fillText(names[i], cx, top + ph + 4);
      const nw = ctx.measureText(names[i]).width;
      boxes.push({ kind: "name", text: names[i], x0: cx - nw / 2, x1: cx + nw / 2, y0: top + ph + 4, y1: top + ph + 15 });
      const valued = !(it.value === null || !Number.isFinite(it.value));
      const y = valued ? Y(Math.min(it.value, yHi)) : top + ph;
      if (valued) {
        ctx.fillStyle = it.color;
        ctx.fillRect(cx - bw / 2, y, bw, top + ph - y);
      }
      ctx.fillStyle = valued ? TEXT : AXIS;
      const tw = ctx.measureText(texts[i]).width;
      if (upright) {
        ctx.save();
        ctx.translate(cx, y - 2);
        ctx.rotate(-Math.PI / 2);
        ctx.textAlign = "left";
        ctx.textBaseline = "middle";
        ctx.fillText(texts[i], 0, 0);
        ctx.restore();
        boxes.push({ kind: "value", text: texts[i], x0: cx - 6, x1: cx + 6, y0: y - 2 - tw, y1: y - 2 });
      } else {
        ctx.textBaseline = "bottom";
        ctx.fillText(texts[i], cx, y - 2);
        boxes.push({ kind: "value", text: texts[i], x0: cx - tw / 2, x1: cx + tw / 2, y0: y - 14, y1: y - 2 });
      }
    });
    // What was drawn where (CSS px), for the layout tests.
    this.canvas.dataset.labels = JSON.stringify(boxes.map((b) => ({ ...b,
      x0: Math.round(b.x0 * 10) / 10, x1: Math.round(b.x1 * 10) / 10, y0: Math.round(b.y0 * 10) / 10, y1: Math.round(b.y1 * 10) / 10 })));
  }
}

/** The bars' names: each item's `label` when all fit `width`, else each one's `short`
 * name, else their numbers (1, 2, ...: the legend's). */
function barNames(ctx, items, width) {
  const fit = (names) => names.every((t) => ctx.measureText(t).width <= width);
  const labels = items.map((it) => String(it.label ?? ""));
  if (fit(labels)) return labels;
  const shorts = items.map((it, i) => String(it.short ?? labels[i]));
  if (fit(shorts)) return shorts;
  return items.map((_, i) => String(i + 1));
}

function truncate(ctx, text, width) {
  if (ctx.measureText(text).width <= width) return text;
  let t = text;
  while (t.length > 1 && ctx.measureText(`${t}…`).width > width) t = t.slice(0, -1);
  return `${t}…`;
}

/** Distinct colours for runs (Tableau 10, as in the 3D view's "colour by run"). */
export const RUN_COLORS = [
  "#4e79a7", "#f28e2b", "#59a14f", "#e15759", "#76b7b2",
  "#edc948", "#b07aa1", "#ff9da7", "#9c755f", "#bab0ac",
];
