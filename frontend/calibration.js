// The Calibration view: make a calibration (simulated capture or upload), list them,
// activate or delete one, and show one in full: every view with its corners and
// stripe, the per-view errors, the camera numbers, the laser points and the plane
// residuals. It also keeps the scan form's "Calibration: …" line up to date.

import { api, el, fmt, loadConfig, showError, showMessage } from "./api.js";
import { parseNumber } from "./numbers.js";

/** A number with 4 significant digits ("-0.0001234", "0.2513"); "–" when missing. */
function sig(v) {
  return v === null || v === undefined || !Number.isFinite(Number(v)) ? "–" : String(Number(Number(v).toPrecision(4)));
}

const SVG = "http://www.w3.org/2000/svg";
const PLOT_W = 320;
const PLOT_H = 180;
const BINS = 24;

function svg(tag, attrs = {}) {
  const node = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, String(v));
  return node;
}

function shortId(id) {
  return `${id.slice(0, 6)}…`;
}

/** What the next scan uses, in one line: "Calibration: 3f2a… (0.05 px, plane 0.01 mm)". */
export function calibrationText(active) {
  if (!active) return "Calibration: the rig's own";
  const plane = active.plane_sigma_mm === null ? "" : `, plane ${fmt(active.plane_sigma_mm, 3)} mm`;
  return `Calibration: ${shortId(active.id)} (${fmt(active.rms_px, 3)} px${plane})`;
}

/** (N,) residuals, mm, as an SVG histogram in µm. */
/** A view's row status: its board (intrinsics) and, for a laser view, its line (plane). */
export function viewStatus(v) {
  if (!v.used) return `dropped: ${v.reason}`;
  if (v.laser_used === false) return `board used; laser line dropped: ${v.laser_reason}`;
  return "used";
}

function histogram(residuals) {
  const box = svg("svg", { viewBox: `0 0 ${PLOT_W} ${PLOT_H}`, class: "plot", role: "img",
    "aria-label": "histogram of the laser plane residuals" });
  if (!residuals.length) return box;
  const um = residuals.map((r) => r * 1000);
  const lim = Math.max(...um.map(Math.abs)) || 1;
  const counts = new Array(BINS).fill(0);
  for (const r of um) counts[Math.min(BINS - 1, Math.floor(((r + lim) / (2 * lim)) * BINS))] += 1;
  const top = Math.max(...counts);
  const w = (PLOT_W - 20) / BINS;
  counts.forEach((c, i) => {
    const h = ((PLOT_H - 30) * c) / top;
    box.append(svg("rect", { x: 10 + i * w, y: PLOT_H - 20 - h, width: w - 1, height: h, class: "bar" }));
  });
  for (const [x, text, anchor] of [[10, `${fmt(-lim, 0)} µm`, "start"], [PLOT_W / 2, "0", "middle"],
    [PLOT_W - 10, `${fmt(lim, 0)} µm`, "end"]]) {
    const label = svg("text", { x, y: PLOT_H - 5, "text-anchor": anchor, class: "axis" });
    label.textContent = text;
    box.append(label);
  }
  return box;
}

/** (N, 3) camera-frame points as an x-z scatter, coloured by the sign of the residual. */
function scatter(points, residuals) {
  const box = svg("svg", { viewBox: `0 0 ${PLOT_W} ${PLOT_H}`, class: "plot", role: "img",
    "aria-label": "the laser points, camera x against z" });
  if (!points.length) return box;
  const xs = points.map((p) => p[0]);
  const zs = points.map((p) => p[2]);
  const [x0, x1, z0, z1] = [Math.min(...xs), Math.max(...xs), Math.min(...zs), Math.max(...zs)];
  const sx = (x) => 10 + ((PLOT_W - 20) * (x - x0)) / (x1 - x0 || 1);
  const sz = (z) => PLOT_H - 10 - ((PLOT_H - 20) * (z - z0)) / (z1 - z0 || 1);
  points.forEach((p, i) => {
    box.append(svg("circle", { cx: sx(p[0]), cy: sz(p[2]), r: 1.2,
      class: residuals[i] >= 0 ? "above" : "below" }));
  });
  return box;
}

export class CalibrationView {
  constructor({ line }) {
    this.line = line;
    this.list = [];
    this.active = null;
    this.shownId = null;
    this.table = document.querySelector("#cal-table tbody");
    this.status = document.getElementById("cal-status");
    document.getElementById("cal-sim-form").addEventListener("submit", (ev) => {
      ev.preventDefault();
      const parsed = parseNumber(document.getElementById("cal-seed").value || "0", { integer: true });
      if (parsed.error || parsed.value < 0) {
        showMessage(`Seed: ${parsed.error ?? "must be 0 or more"}`, "error");
        return;
      }
      const seed = parsed.value;
      this._make(() => api.post("/api/calibrations", { simulated: { seed } }), "rendering and calibrating");
    });
    document.getElementById("cal-upload-form").addEventListener("submit", (ev) => {
      ev.preventDefault();
      const manifest = document.getElementById("cal-manifest").files[0];
      const images = document.getElementById("cal-images").files;
      if (!manifest) {
        showMessage("Choose the calibration manifest (JSON) and its images first.", "error");
        return;
      }
      const form = new FormData();
      form.append("manifest", manifest);
      for (const f of images) form.append("images", f, f.name);
      this._make(() => api.upload("/api/calibrations", form), `calibrating from ${images.length} images`);
    });
  }

  async refresh() {
    try {
      const res = await api.get("/api/calibrations");
      this.list = res.data;
      this.active = res.active;
      this.station = res.station ?? "";
    } catch (err) {
      showError("Loading the calibrations failed", err);
      return;
    }
    this.line.textContent = calibrationText(this.active);
    this._renderList();
  }

  async _make(call, what) {
    const buttons = [document.getElementById("cal-sim"), document.getElementById("cal-upload")];
    for (const b of buttons) b.disabled = true;
    this.status.textContent = `${what}…`;
    try {
      const cal = await call();
      this.status.textContent = `calibrated: ${fmt(cal.rms_px, 3)} px` +
        (cal.plane_sigma_mm === null ? " (camera only)" : `, plane ${fmt(cal.plane_sigma_mm, 3)} mm`);
      await this.refresh();
      this.show(cal);
    } catch (err) {
      this.status.textContent = "";
      showError("The calibration failed", err);
    } finally {
      for (const b of buttons) b.disabled = false;
    }
  }

  _renderList() {
    document.getElementById("cal-empty").hidden = this.list.length > 0;
    const own = new Set(this.list.filter((c) => !c.station || c.station === this.station).map((c) => c.id));
    this.table.replaceChildren(...this.list.map((c) => el("tr", { dataset: { id: c.id }, class: c.active ? "active" : "" },
      el("td", {}, el("a", { href: "#", onclick: (ev) => { ev.preventDefault(); this.open(c.id); } }, shortId(c.id)),
        c.active ? el("span", { class: "badge", dataset: { status: "finished" } }, "active") : null,
        !own.has(c.id) ? el("span", { class: "badge", title: "made on another station of the shared history: its views stay there" }, `station ${c.station}`) : null),
      el("td", {}, c.source ?? "–"),
      el("td", {}, c.created ? new Date(c.created).toLocaleString() : "–"),
      el("td", { class: "num" }, fmt(c.rms_px, 3)),
      el("td", { class: "num" }, c.plane_sigma_mm === null ? "camera only" : fmt(c.plane_sigma_mm, 3)),
      el("td", { class: "num" }, `${c.views_used} / ${c.views}`),
      el("td", {},
        el("button", { type: "button", class: "btn small", disabled: c.active || !c.laser_plane || !own.has(c.id),
          onclick: () => this._act(() => api.post(`/api/calibrations/${c.id}/activate`), "Activating") }, "Activate"),
        el("button", { type: "button", class: "btn small danger", disabled: c.active || !own.has(c.id),
          onclick: () => this._act(() => api.del(`/api/calibrations/${c.id}`), "Deleting") }, "Delete")),
    )));
    if (this.active) {
      this.table.append(el("tr", {}, el("td", { colspan: 7 },
        el("button", { type: "button", class: "btn small",
          onclick: () => this._act(() => api.post("/api/calibrations/rig/activate"), "Going back to the rig's own calibration") },
        "Use the rig's own calibration"))));
    }
  }

  async _act(call, what) {
    try {
      await call();
      await loadConfig(); // the active calibration's sensor (size, thresholds) in /api/config
    } catch (err) {
      showError(`${what} failed`, err);
    }
    await this.refresh();
  }

  async open(id) {
    try {
      this.show(await api.get(`/api/calibrations/${encodeURIComponent(id)}`));
    } catch (err) {
      showError("Loading the calibration failed", err);
    }
  }

  /** Show one calibration in full (the body of GET /api/calibrations/{id}). */
  show(cal) {
    this.shownId = cal.id;
    const r = cal.result;
    document.getElementById("cal-detail").hidden = false;
    document.getElementById("cal-detail-title").textContent =
      `Calibration ${shortId(cal.id)} · ${cal.source} · RMS ${fmt(cal.rms_px, 3)} px · ${cal.views_used} of ${cal.views} views used`;
    const u = r.uncertainties;
    const rows = [
      ["fx (px)", `${fmt(r.camera.fx, 2)} ± ${fmt(u.fx_std_px, 2)}`],
      ["fy (px)", `${fmt(r.camera.fy, 2)} ± ${fmt(u.fy_std_px, 2)}`],
      ["cx (px)", `${fmt(r.camera.cx, 2)} ± ${fmt(u.cx_std_px, 2)}`],
      ["cy (px)", `${fmt(r.camera.cy, 2)} ± ${fmt(u.cy_std_px, 2)}`],
      // 4 significant digits each: a small k3 or p2 does not read as 0.0000 (issue 24)
      ["distortion", r.camera.dist.map((d) => sig(d)).join(", ")],
      ["laser plane", r.laser_plane_camera ? `n (${r.laser_plane_camera.normal.map((v) => fmt(v, 5)).join(", ")}), d ${fmt(r.laser_plane_camera.d_mm, 3)} mm` : "none (camera only)"],
      ["scan direction", r.scan_dir_camera ? `(${r.scan_dir_camera.map((v) => fmt(v, 4)).join(", ")})` : "–"],
      ["stage top", r.stage_top ?? "–"],
    ];
    const t = r.turntable;
    if (t) {
      rows.push(
        ["turntable axis", `(${t.axis_camera.map((v) => fmt(v, 5)).join(", ")}) camera frame`],
        ["turntable origin", `(${t.t_camera_turntable_mm.map((v) => fmt(v, 3)).join(", ")}) mm, board origin ${fmt(t.board_origin_height_mm, 2)} mm above the plate`],
        ["axis fit", `${t.view_count} views over ${fmt(t.span_deg, 1)}°, RMS ${fmt(t.rms_px, 3)} px, ${fmt(t.rms_mm, 4)} mm (circle fit ${fmt(t.circle_fit.rms_px, 3)} px)`],
      );
    }
    document.querySelector("#cal-camera tbody").replaceChildren(
      ...rows.map(([k, v]) => el("tr", {}, el("th", {}, k), el("td", {}, v))));
    document.getElementById("cal-sigma").textContent = cal.plane_sigma_mm === null ? "no laser plane"
      : `σ ${fmt(cal.plane_sigma_mm, 4)} mm over ${cal.residuals_mm.length} points`;
    document.getElementById("cal-residuals").replaceChildren(histogram(cal.residuals_mm));
    document.getElementById("cal-points").replaceChildren(scatter(cal.laser_points_mm, cal.residuals_mm));
    document.querySelector("#cal-views tbody").replaceChildren(...cal.per_view.map((v) => el("tr", {},
      el("td", {}, String(v.index)),
      el("td", {}, v.laser ? `${v.image} + ${v.laser}` : v.image),
      el("td", { class: "num" }, v.rms_px === null ? "–" : fmt(v.rms_px, 3)),
      el("td", { class: v.used && v.laser_used !== false ? "ok-text" : "bad-text" }, viewStatus(v)),
      el("td", { class: "num" }, String(v.corners)),
      el("td", { class: "num" }, v.stripe_points ? String(v.stripe_points) : "–"),
      el("td", { class: "num" }, v.turntable_deg == null ? "–" : fmt(v.turntable_deg, 2)),
      el("td", { class: "num" }, v.axis_rms_px == null ? "–" : `${fmt(v.axis_rms_px, 3)} px / ${fmt(v.axis_rms_mm, 4)} mm`),
    )));
    document.getElementById("cal-gallery").replaceChildren(...cal.per_view.map((v) => el("figure", {},
      el("img", { src: v.image_url, alt: `view ${v.index}: ${v.image} with its detected corners`, loading: "lazy" }),
      el("figcaption", { class: "muted small" }, `${v.index}: ${v.image} · ${v.rms_px === null ? "no board" : `${fmt(v.rms_px, 3)} px`}`),
    )));
  }
}
