// The live view of one scan over its websocket (/ws/scans/{id}): the stripe image with
// its centres, ASW / exposure / R_eff and R_in over frames, progress and time left.

import { ACTIVE, api, config, fmt, fmtDuration, fmtInt, wsProtocols, wsUrl } from "./api.js";
import { LineChart } from "./charts.js";
import { loadLastFrame } from "./lastframe.js";
import { setupEcho } from "./numbers.js";
import { drawAxes, previewLayout } from "./preview_zoom.js";
import { emptyText, prepare } from "./plot2d.js";

/** Camera columns at full resolution, V_c of R_eff = N_eff / (V_c * N_val): the sensor's
 * width from GET /api/config (the active calibration's sensor profile, or the default
 * sensor's); null before it answered. */
export function sensorColumns() {
  const cfg = config();
  return cfg?.sensor?.width_px ?? null;
}

/** R_eff from points and used frames (null while unknown). */
function rEff(points, used) {
  const columns = sensorColumns();
  return columns && used ? points / (columns * used) : null;
}

const OK = "#3fb950";
const BAD = "#f0524a";
const BAND = "rgba(63, 185, 80, 0.13)";
/** Longest wait before new frames are drawn, ms. */
const RENDER_MS = 200;

// A run's name for people lives in names.js; re-exported for the modules that import it here.
import { runName } from "./names.js";
export { runName };

/** The run's ASW band, px: from its configuration, else the workstation's default
 * (null before GET /api/config answered). */
export function bandOf(scan) {
  const band = scan?.config?.band_px;
  if (Array.isArray(band) && band.length === 2) return band;
  const cfg = config();
  return cfg ? cfg.defaults.band_px : null;
}

/** Shade a chart's band (the run's, see bandOf) and say it in the element `labelId`. */
export function showBand(chart, scan, labelId, color) {
  const band = bandOf(scan);
  const label = document.getElementById(labelId);
  if (!band) {
    chart.setBands([]);
    label.textContent = "band –";
    return;
  }
  const [lo, hi] = band;
  chart.options.yMax = hi + 4;
  chart.setBands([{ from: lo, to: hi, color }]);
  label.textContent = `band ${lo}–${hi} px`;
}

/** The run bar's word for a run: its phase (the server's), "stopping…" once the server
 * took an abort that has not ended the run yet. */
export function phaseText(scan) {
  if (scan.status !== "running") return scan.status;
  if (scan.phase === "building_surface") {
    const done = scan.surface_progress === null || scan.surface_progress === undefined ? "" : ` ${Math.round(100 * scan.surface_progress)} %`;
    return `${scan.abort_requested_at ? "stopping… · " : ""}building surface${done}`;
  }
  return scan.abort_requested_at ? "stopping…" : "acquiring";
}

export class LiveView {
  /** @param {{onEnd?: (scan: object) => void, onChange?: (scan: object) => void, onPreview?: (msg: object) => void, onFrames?: (scan: object, progress: {progress: number, frames: number, points: number}) => void}} opts */
  constructor({ onEnd = () => {}, onChange = () => {}, onPreview = () => {}, onFrames = () => {} } = {}) {
    this.onEnd = onEnd;
    this.onChange = onChange;
    this.onFrames = onFrames; // the run's progress from its frames, for the run store
    this.onPreview = onPreview; // the profiler's live profile (profiler.js)
    this.previewBox = null; // where the picture lies in #preview-canvas: {x0, y0, scale, width}
    this.scan = null;
    this.ws = null;
    this.ended = true;
    this.retries = 0;
    this.previewMeta = null;
    this.bitmap = null;
    this.bitmapMeta = null;
    this.startedAt = null;

    this.previewCanvas = document.getElementById("preview-canvas");
    this.showCenters = document.getElementById("show-centers");
    this.showCenters.addEventListener("change", () => this._drawPreview());
    this.showSaturation = document.getElementById("show-saturation");
    this.showSaturation.addEventListener("change", () => {
      this._prepareFrame();
      this._drawPreview();
    });
    this.frameCanvas = document.createElement("canvas");
    this.zoomStripe = document.getElementById("zoom-stripe");
    this.zoomStripe?.addEventListener("change", () => this._drawPreview());
    new ResizeObserver(() => this._drawPreview()).observe(this.previewCanvas);

    this.aswChart = new LineChart(document.getElementById("asw-chart"), {
      xLabel: "frame", xInteger: true, yLabel: "ASW (px)", yMin: 0, emptyText: "ASW appears here as frames arrive",
    });
    this.exposureChart = new LineChart(document.getElementById("exposure-chart"), {
      xLabel: "frame", xInteger: true, yLabel: "exposure (ms)", yMin: 0, yMinSpan: 0.5, emptyText: "no frames yet",
    });
    this.ratesChart = new LineChart(document.getElementById("rates-chart"), {
      xLabel: "frame", xInteger: true, yLabel: "ratio", yMin: 0, yMax: 1, emptyText: "no frames yet",
    });
    this._reset();
    this.timer = setInterval(() => this._renderProgress(), 1000);
  }

  /** Draw again (e.g. once the workstation's default band is known). */
  refresh() {
    this._renderAll();
  }

  /** The id of the run shown, or null. */
  get scanId() {
    return this.scan ? this.scan.id : null;
  }

  /** Whether the run shown is queued or running. */
  get active() {
    return Boolean(this.scan && ACTIVE.has(this.scan.status) && !this.ended);
  }

  /** Follow a run (ScanPublic): reset the view and open its websocket. */
  attach(scan) {
    this._closeSocket();
    this.scan = scan;
    this.ended = !ACTIVE.has(scan.status);
    this.retries = 0;
    this._reset();
    this._renderHeader();
    if (this.ended) {
      this._loadFinished(scan);
    } else {
      this._connect();
    }
    this.onChange(scan);
  }

  /** The ended run shown changed elsewhere (the run store: its files deleted, say):
   * its header and numbers as they are now. A live run's own websocket says its news. */
  update(scan) {
    if (!this.scan || scan.id !== this.scan.id || !this.ended) return;
    this.scan = scan;
    this._renderHeader();
    this._renderTiles();
    this.onChange(scan);
  }

  _resetData() {
    this.frames = [];
    this.d = { index: [], asw: [], exposure: [], valid: [], reff: [], rin: [] };
    this.nValid = 0; // ASW in the band (FrameRecord.valid), every mode
    this.nInvalid = 0;
    this.nUsed = 0; // centres became points (FrameRecord.used): R_eff's N_val
    this.nRetaken = 0; // out-of-band frames taken again at the same position
    this.nKept = 0; // out-of-band frames whose centres were kept (FrameRecord.kept_out_of_band)
    this.totalPoints = 0;
    this.lastFrame = null;
  }

  _reset() {
    this._resetData();
    this.previewMeta = null;
    this.bitmap = null;
    this.bitmapMeta = null;
    this.startedAt = null;
    this.previewCanvas.dataset.frames = "0";
    document.getElementById("preview-info").textContent = "waiting for frames";
    this._drawPreview();
    this._renderCharts();
    this._renderTiles();
  }

  // ------------------------------------------------------------------ websocket

  _connect() {
    const id = this.scan.id;
    const ws = new WebSocket(wsUrl(`/ws/scans/${encodeURIComponent(id)}`), wsProtocols());
    ws.binaryType = "blob";
    this.ws = ws;
    ws.addEventListener("message", (ev) => {
      if (this.ws !== ws) return;
      if (typeof ev.data === "string") this._onMessage(JSON.parse(ev.data));
      else this._onPreviewImage(ev.data);
    });
    ws.addEventListener("close", () => {
      if (this.ws !== ws) return;
      this.ws = null;
      if (!this.ended) this._recheck(id);
    });
  }

  _closeSocket() {
    const ws = this.ws;
    this.ws = null;
    if (ws && ws.readyState <= WebSocket.OPEN) ws.close();
  }

  /** The socket closed without an end message: look the run up, reconnect if it goes on. */
  async _recheck(id) {
    const wait = Math.min(1000 * 2 ** this.retries, 8000);
    this.retries += 1;
    await new Promise((r) => setTimeout(r, wait));
    if (this.scanId !== id || this.ended) return;
    try {
      const scan = await api.get(`/api/scans/${encodeURIComponent(id)}`);
      if (this.scanId !== id) return;
      if (ACTIVE.has(scan.status)) {
        this.scan = scan;
        this._connect();
      } else {
        this._finish(scan);
      }
    } catch (err) {
      if (this.scanId === id && err.status !== 404) this._recheck(id);
    }
  }

  _onMessage(msg) {
    switch (msg.type) {
      case "state": {
        // On connect, and again when a queued run starts: the frames so far, compact.
        this.scan = msg.scan;
        this.retries = 0;
        const trace = msg.trace ?? [];
        const last = this.frames.length ? this.frames[this.frames.length - 1].index : -1;
        const missing = trace.filter((f) => f.index > last);
        for (const f of missing) this._addFrame(f);
        if (missing.length) {
          this.totalPoints = msg.scan.points ?? this.totalPoints;
          this._fillPoints(msg.scan.id);
        }
        this._renderAll();
        this.onChange(this.scan);
        break;
      }
      case "frame":
        this._addFrame(msg);
        this._renderSoon();
        break;
      case "frames":
        for (const f of msg.frames) this._addFrame(f);
        this._renderSoon();
        break;
      case "preview":
        this.previewMeta = msg;
        this.onPreview(msg);
        break;
      case "end":
        this._finish(msg.scan);
        break;
      default:
        break;
    }
  }

  /** Compact frames carry no point counts: take them from the run's full trace. */
  async _fillPoints(id) {
    let frames;
    try {
      ({ frames } = await api.get(`/api/scans/${encodeURIComponent(id)}/trace`));
    } catch {
      return; // R_eff stays unknown for those frames
    }
    if (this.scanId !== id) return;
    const byIndex = new Map(frames.map((f) => [f.index, f]));
    const merged = this.frames.map((f) => (f.points === undefined && byIndex.has(f.index) ? byIndex.get(f.index) : f));
    const live = this.frames.length ? this.frames[this.frames.length - 1].index : -1;
    for (const f of frames) if (f.index > live) merged.push(f);
    const { lastFrame, scan } = this;
    this._resetData();
    for (const f of merged) this._addFrame(f);
    this.lastFrame = lastFrame ?? this.lastFrame;
    this.scan = scan;
    this._renderAll();
  }

  _addFrame(f) {
    const d = this.d;
    if (d.index.length && f.index <= d.index[d.index.length - 1]) return;
    this.frames.push(f);
    if (this.scan && this.scan.status === "queued") this.scan = { ...this.scan, status: "running" };
    if (this.startedAt === null) this.startedAt = Date.now() - 1000 * (f.time_s ?? 0);
    d.index.push(f.index);
    d.asw.push(f.asw_px ?? null);
    d.exposure.push(f.exposure_ms);
    d.valid.push(Boolean(f.valid));
    if (f.valid) this.nValid += 1;
    else this.nInvalid += 1;
    if (f.used) this.nUsed += 1;
    const prev = this.lastFrame;
    if (prev && !prev.used && Math.abs(prev.stage_mm - f.stage_mm) < 1e-9) this.nRetaken += 1;
    if (f.kept_out_of_band) this.nKept += 1;
    let known = true;
    if (f.total_points !== undefined) this.totalPoints = f.total_points;
    else if (f.points !== undefined) this.totalPoints += f.points;
    else known = false;
    const n = d.index.length;
    d.rin.push(this.nInvalid / n);
    d.reff.push(known ? rEff(this.totalPoints, this.nUsed) : null);
    if (f.progress !== undefined && this.scan) this.scan = { ...this.scan, progress: f.progress };
    this.lastFrame = f;
  }

  async _onPreviewImage(blob) {
    const meta = this.previewMeta;
    this.previewMeta = null;
    if (!meta) return;
    const scanId = this.scanId;
    let bitmap;
    try {
      bitmap = await createImageBitmap(blob);
    } catch {
      return; // a damaged picture: the next one replaces it
    }
    if (this.scanId !== scanId) return;
    this._showPicture(meta, bitmap);
  }

  /** An ended run's last frame, as the workstation kept it (lastframe.js). */
  async _showLastFrame(scanId) {
    const last = await loadLastFrame(scanId);
    if (!last || this.scanId !== scanId) return;
    this._showPicture(last.meta, last.bitmap);
    if (last.meta.profile) this.onPreview(last.meta); // its live profile too (issue 24)
  }

  _showPicture(meta, bitmap) {
    this.bitmap?.close?.();
    this.bitmap = bitmap;
    this.bitmapMeta = meta;
    this._prepareFrame();
    this.previewCanvas.dataset.frames = String(Number(this.previewCanvas.dataset.frames) + 1);
    this.previewCanvas.dataset.index = String(meta.index);
    const asw = this._frameValue(meta.index, "asw");
    const info = document.getElementById("preview-info");
    info.textContent = `#${meta.index}` + (asw !== null && asw !== undefined ? ` · ${fmt(asw, 2)} px` : "");
    info.title = `frame ${meta.index}: ${meta.centers.length} centres shown, ${meta.width} × ${meta.height} preview`;
    this._drawPreview();
  }

  /** The picture to draw: the JPEG, with saturated pixels in magenta when asked. */
  _prepareFrame() {
    const bmp = this.bitmap;
    if (!bmp) return;
    const c = this.frameCanvas;
    c.width = bmp.width;
    c.height = bmp.height;
    const ctx = c.getContext("2d", { willReadFrequently: true });
    ctx.drawImage(bmp, 0, 0);
    if (!this.showSaturation.checked) return;
    const img = ctx.getImageData(0, 0, c.width, c.height);
    const px = img.data;
    let saturated = 0;
    for (let i = 0; i < px.length; i += 4) {
      if (px[i] >= 250) {
        px[i] = 255; px[i + 1] = 0; px[i + 2] = 200;
        saturated += 1;
      }
    }
    if (saturated) ctx.putImageData(img, 0, 0);
  }

  _frameValue(index, key) {
    const i = this.d.index.lastIndexOf(index);
    return i >= 0 ? this.d[key][i] : null;
  }

  /** A finished run opened from elsewhere: its trace from the API, no socket. */
  async _loadFinished(scan) {
    try {
      const { frames } = await api.get(`/api/scans/${encodeURIComponent(scan.id)}/trace`);
      if (this.scanId !== scan.id) return;
      for (const f of frames) this._addFrame(f);
    } catch {
      // No trace (e.g. a failed run): the header still says what happened.
    }
    this._renderAll();
    this._showLastFrame(scan.id);
  }

  _finish(scan) {
    this.ended = true;
    this.scan = scan;
    this._closeSocket();
    this._showLastFrame(scan.id); // the run's very last frame (previews come at most 10/s)
    this._renderAll();
    this.onChange(scan);
    this.onEnd(scan);
  }

  // ------------------------------------------------------------------ drawing

  /** Draw within RENDER_MS: frames come faster than the page needs to redraw (a redraw
   * per frame kept the page's main thread busy, and clicks waited). */
  _renderSoon() {
    if (this._renderTimer) return;
    this._renderTimer = setTimeout(() => {
      this._renderTimer = null;
      this._renderAll();
      if (this.scan && !this.ended) {
        this.onFrames(this.scan, { progress: this.scan.progress, frames: this.d.index.length, points: this.totalPoints });
      }
    }, RENDER_MS);
  }

  _renderAll() {
    this._renderHeader();
    this._renderCharts();
    this._renderTiles();
  }

  _renderHeader() {
    const scan = this.scan;
    document.getElementById("run-name").textContent = scan ? runName(scan) : "no scan yet";
    document.getElementById("run-name").title = scan ? `run ${scan.id}` : "";
    document.getElementById("run-setup").textContent = setupEcho(scan);
    const badge = document.getElementById("run-status");
    badge.dataset.status = scan ? scan.status : "none";
    badge.dataset.phase = scan?.phase ?? "none";
    badge.textContent = scan ? phaseText(scan) : "idle";
    if (scan?.error) badge.title = scan.error;
    else badge.removeAttribute("title");
    this._renderProgress();
  }

  _renderProgress() {
    const scan = this.scan;
    const p = scan ? Math.min(Math.max(scan.progress ?? 0, 0), 1) : 0;
    const bar = document.getElementById("progress");
    bar.dataset.status = scan ? scan.status : "none";
    bar.querySelector(".progress-fill").style.width = `${(p * 100).toFixed(1)}%`;
    bar.setAttribute("aria-valuenow", (p * 100).toFixed(0));
    document.getElementById("progress-text").textContent = scan ? `${(p * 100).toFixed(0)} %` : "–";
    const left = document.getElementById("time-left");
    if (!scan) {
      left.textContent = "–";
      return;
    }
    const started = scan.started_at ? Date.parse(scan.started_at) : this.startedAt;
    if (scan.status === "queued") {
      left.textContent = "waiting for the rig";
    } else if (scan.status === "running" && scan.phase === "building_surface" && !this.ended) {
      // Acquisition is over: the frames are in, the surface is being built.
      document.getElementById("progress-text").textContent = `${fmtInt(scan.frames)} frames`;
      left.textContent = "building surface…";
    } else if (scan.status === "running" && !this.ended) {
      const elapsed = started ? (Date.now() - started) / 1000 : null;
      if (elapsed !== null && p > 0.005) {
        left.textContent = `${fmtDuration((elapsed * (1 - p)) / p)} left · ${fmtDuration(elapsed)} elapsed`;
      } else {
        left.textContent = elapsed !== null ? `${fmtDuration(elapsed)} elapsed` : "starting…";
      }
    } else {
      const ended = scan.ended_at ? Date.parse(scan.ended_at) : null;
      left.textContent = started && ended ? `took ${fmtDuration((ended - started) / 1000)}` : scan.status;
    }
  }

  _renderCharts() {
    const d = this.d;
    const colors = d.valid.map((v) => (v ? OK : BAD));
    showBand(this.aswChart, this.scan, "asw-band", BAND);
    this.aswChart.setMarkers({ xs: d.index, colors });
    this.aswChart.setSeries([
      { name: "", color: "rgba(201, 209, 217, 0.45)", xs: d.index, ys: d.asw, width: 1, dots: true, dotColors: colors },
    ]);
    this.exposureChart.setMarkers({ xs: d.index, colors });
    this.exposureChart.setSeries([
      { name: "", color: "#e2a03d", xs: d.index, ys: d.exposure, width: 1.5, dots: d.index.length < 300, dotColors: colors },
    ]);
    this.ratesChart.setSeries([
      { name: "R_eff", color: "#4e9bd6", xs: d.index, ys: d.reff, width: 2 },
      { name: "R_in", color: BAD, xs: d.index, ys: d.rin, width: 2 },
    ]);
    const canvas = document.getElementById("asw-chart");
    canvas.dataset.frames = String(d.index.length);
  }

  _renderTiles() {
    const n = this.d.index.length;
    const m = this.ended && this.scan?.metrics ? this.scan.metrics : {};
    const rin = m.R_in ?? (n ? this.nInvalid / n : null);
    const reff = m.R_eff ?? rEff(this.totalPoints, this.nUsed);
    const f = this.lastFrame;
    const set = (id, text) => { document.getElementById(id).textContent = text; };
    set("m-frames", fmtInt(n || this.scan?.frames || null));
    // Ended: the server's counts (the same definition; frames the page missed included).
    const valid = m.valid_frames ?? this.nValid;
    const invalid = m.invalid_frames ?? this.nInvalid;
    set("m-valid", n || m.frames ? `${fmtInt(valid)} / ${fmtInt(invalid)}` : "–");
    set("m-rin", fmt(rin, 3));
    set("m-reff", fmt(reff, 3));
    set("m-points", fmtInt(this.totalPoints || this.scan?.points || null));
    set("m-asw", f ? fmt(f.asw_px, 2) : "–");
    set("m-exposure", f ? fmt(f.exposure_ms, 3) : "–");
    // ScanConfig.out_of_band: an operator's adaptive run retakes, the paper's drops
    const oob = m.out_of_band;
    set("m-retaken", oob ? `${fmtInt(oob.retaken_frames)} / ${fmtInt(oob.kept_frames)}`
      : n ? `${fmtInt(this.nRetaken)} / ${fmtInt(this.nKept)}` : "–");
    document.getElementById("m-retaken").title = oob ? `out-of-band frames: ${oob.policy}` : "";
    set("m-rmse", m.truth_rmse_mm !== undefined && m.truth_rmse_mm !== null ? `${fmt(m.truth_rmse_mm, 3)} mm` : "–");
  }

  _drawPreview() {
    const canvas = this.previewCanvas;
    const { ctx, w, h } = prepare(canvas);
    ctx.fillStyle = "#000";
    ctx.fillRect(0, 0, w, h);
    const bmp = this.bitmap;
    const meta = this.bitmapMeta;
    if (!bmp || !meta) {
      this.previewBox = null;
      delete canvas.dataset.rows;
      emptyText(ctx, w, h, this.active ? "waiting for the first stripe image…" : "the stripe image of the running scan appears here");
      return;
    }
    // preview_zoom.js: the rows around the stripe (when asked) and axes in camera px
    const layout = previewLayout(meta, w, h, this.zoomStripe?.checked ?? false);
    const { src, dst, sx, sy } = layout;
    this.previewCanvas.dataset.rows = `${Math.round(src.y)}-${Math.round(src.y + src.h)}`;
    // where the picture's columns sit, for profiler.js's column clicks (CSS px, JPEG px)
    this.previewBox = { x0: dst.x - src.x * sx, y0: dst.y - src.y * sy, scale: sx, width: meta.width };
    ctx.imageSmoothingEnabled = sy < 3; // zoomed in: show the pixels
    ctx.drawImage(this.frameCanvas, src.x, src.y, src.w, src.h, dst.x, dst.y, dst.w, dst.h);
    // axes in camera px: the sensor's width over the preview's (1 before the config)
    drawAxes(ctx, layout, (sensorColumns() ?? meta.width) / meta.width);
    if (this.showCenters.checked && meta.centers.length) {
      ctx.fillStyle = "rgba(0, 230, 255, 0.8)";
      const rx = Math.max(0.5, sx * 0.45), ry = Math.max(0.5, Math.min(sy * 0.2, 2));
      for (const [col, row] of meta.centers) {
        if (row < src.y || row > src.y + src.h) continue;
        ctx.fillRect(dst.x + (col + 0.5) * sx - rx, dst.y + (row + 0.5 - src.y) * sy - ry, 2 * rx, 2 * ry);
      }
    }
  }
}
