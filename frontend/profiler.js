// Profiler tools of the Scan view (issue 15): the live profile (Z against X in mm, from
// the preview messages' `profile`; after a reload, the kept last frame's), the
// cross-section of a clicked column of the stripe image (GET /api/scans/{id}/cross-section)
// and the height map of an ended run (heightmap.js).

import { ACTIVE, api, fmt } from "./api.js";
import { HeightMapCard } from "./heightmap.js";
import { GHOST, axes, emptyText, prepare, span } from "./plot2d.js";

const OK = "#3fb950";
const GREY = "#6e7681";
const SAT = "#ff00c8";
const FIT = "#e2a03d";
const POLL_MS = 600;
const ZOOM_ROWS = 40; // rows shown each side of the peak when zoomed on the stripe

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
