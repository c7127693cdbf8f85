// Compare: any selection of runs (GET /api/compare?ids=...): overlaid ASW traces with the
// band, R_eff / R_in / points / holes / truth error bars, and a table of the metrics side
// by side, the cost of each run (frames, points per frame, scan time) among them.
//
// No poll of its own: the page's run store (runstore.js) says when a compared run
// changes; its status shows at once, and the comparison (traces, metrics, verdict) is
// read again at most every REFETCH_MS while changes come, while the view is shown.

import { ACTIVE, api, el, fmt, fmtInt, showError } from "./api.js";
import { BarChart, LineChart } from "./charts.js";
import { showBand } from "./live.js";
import { fixedText, runColor, runName, shortNames } from "./names.js";

const REFETCH_MS = 2000;

// Rows of the metrics table: [key, label, digits].
const METRIC_ROWS = [
  ["R_eff", "R_eff (effective points / columns × valid frames)", 3],
  ["R_in", "R_in (invalid frames / frames)", 3],
  ["in_band_fraction", "frames with ASW in the band", 3],
  ["points", "points", 0],
  ["frames", "frames", 0],
  ["frames_per_profile", "frames per profile", 0],
  ["points_per_frame", "points per captured frame", 1],
  ["scan_time_s", "scan time at the camera's rate (s)", 2],
  ["holes", "holes", 0],
  ["coverage", "coverage of the footprint", 3],
  ["truth_rmse_mm", "truth RMSE, normal distance (mm)", 4],
  ["truth_bias_mm", "truth bias, mean signed (mm)", 4],
  ["truth_std_mm", "truth scatter, std (mm)", 4],
  ["truth_p95_mm", "truth p95 |error| (mm)", 4],
  ["avr_px", "AVR (px)", 3],
  ["rmse_px", "ASW RMSE to target (px)", 3],
];

/** How a run's exposure mode reads in the table. */
function modeText(r) {
  if (r.mode === "fixed") return fixedText(r, 3);
  if (r.mode === "multi_exposure") return `multi-exposure · ${r.config?.exposures ?? "?"} × around ${fmt(r.exposure_ms, 3)} ms`;
  return `adaptive · ${r.controller}`;
}

export class CompareView {
  /** @param {{store: import("./runstore.js").RunStore, show3d?: ((ids: string[], layout: string) => Promise<void>) | null}} opts */
  constructor({ store, show3d = null }) {
    this.store = store;
    this.ids = [];
    this.runs = [];
    this.verdict = null;
    this.note = "";
    this.timer = null; // a refetch due
    this.lastFetch = -Infinity;
    this.stale = false; // a compared run changed while the view was hidden
    this.view = document.getElementById("view-compare");
    this.show3d = null;
    this.x = "stage_mm";
    this.aswChart = new LineChart(document.getElementById("compare-asw-chart"), {
      xLabel: "stage position (mm)", yLabel: "ASW (px)", yMin: 0,
    });
    this.bars = {
      reff: new BarChart(document.getElementById("bar-reff"), { title: "R_eff", yMax: 1, format: (v) => v.toFixed(3) }),
      rin: new BarChart(document.getElementById("bar-rin"), { title: "R_in", yMax: 1, format: (v) => v.toFixed(3) }),
      points: new BarChart(document.getElementById("bar-points"), { title: "Points", integer: true, format: (v) => fmtInt(v) }),
      holes: new BarChart(document.getElementById("bar-holes"), { title: "Holes", integer: true, format: (v) => fmtInt(v) }),
      rmse: new BarChart(document.getElementById("bar-rmse"), { title: "Truth RMSE (mm)", format: (v) => v.toFixed(3) }),
    };
    for (const input of document.querySelectorAll('input[name="compare-x"]')) {
      input.addEventListener("change", () => {
        this.x = input.value;
        this.aswChart.options.xLabel = this.x === "index" ? "frame" : "stage position (mm)";
        this._render();
      });
    }
    document.getElementById("show3d-overlay").addEventListener("click", () => this._show3d("overlay"));
    document.getElementById("show3d-side").addEventListener("click", () => this._show3d("side_by_side"));
    this.setShow3d(show3d);
    store.subscribe((change) => this._onStore(change));
  }

  /** The 3D view's layouts of the compared runs (null: the workstation has none). */
  setShow3d(show3d) {
    this.show3d = show3d;
    document.getElementById("compare-3d").hidden = !show3d;
  }

  /** A change of the store: a compared run's status at once (from the store), a deleted
   * one leaves the comparison, and the comparison is read again soon. */
  _onStore(change) {
    if (change.type === "deleted" && this.has(change.id)) {
      this.ids = this.ids.filter((id) => id !== change.id);
      this.runs = this.runs.filter((r) => r.id !== change.id);
      this._render();
      this._refetchSoon();
      return;
    }
    if (change.type !== "run" || !this.has(change.id)) return;
    const at = this.runs.findIndex((r) => r.id === change.id);
    if (at >= 0) {
      const { trace } = this.runs[at];
      this.runs[at] = { ...change.scan, trace };
      this._render();
    }
    this._refetchSoon();
  }

  /** Read the comparison again, at most every REFETCH_MS (later if hidden: on show). */
  _refetchSoon() {
    if (this.view.hidden) {
      this.stale = true;
      return;
    }
    if (this.timer) return;
    const wait = Math.max(this.lastFetch + REFETCH_MS - performance.now(), 0);
    this.timer = setTimeout(() => this.refresh(), wait);
  }

  /** Compare these runs; `note` says where they come from (e.g. Ta and Tb). */
  async show(ids, note = "") {
    this.ids = [...ids];
    this.note = note;
    await this.refresh();
  }

  /** Whether a run is among those compared. */
  has(id) {
    return this.ids.includes(id);
  }

  async refresh() {
    clearTimeout(this.timer);
    this.timer = null;
    this.stale = false;
    if (this.ids.length === 0) {
      this.runs = [];
      this._render();
      return;
    }
    const ids = this.ids.join(",");
    this.lastFetch = performance.now();
    try {
      const q = new URLSearchParams({ ids });
      const { runs, verdict } = await api.get(`/api/compare?${q}`);
      if (this.ids.join(",") !== ids) return; // the selection changed meanwhile
      // A run the store has newer news of (its end came meanwhile) shows the store's.
      this.runs = runs.map((r) => {
        const now = this.store.get(r.id);
        return now && ACTIVE.has(r.status) && !ACTIVE.has(now.status) ? { ...now, trace: r.trace } : r;
      });
      this.verdict = verdict ?? null;
      this._render();
      if (this.runs.some((r) => r.status !== (this.store.get(r.id)?.status ?? r.status))) this._refetchSoon();
    } catch (err) {
      showError("Loading the comparison failed", err);
    }
  }

  _render() {
    const empty = this.runs.length === 0;
    document.getElementById("compare-empty").hidden = !empty;
    document.getElementById("compare-body").hidden = empty;
    const view = document.getElementById("compare-view");
    view.dataset.runs = String(this.runs.length);
    const pending = this.runs.filter((r) => ACTIVE.has(r.status)).length;
    const parts = [...new Set(this.runs.map((r) => r.part))];
    document.getElementById("compare-note").textContent = [
      parts.length && !parts.every((p) => this.note.includes(p))
        ? `${parts.length === 1 ? "part" : "parts"} ${parts.join(", ")}` : "",
      this.note,
      pending ? `${pending} of ${this.runs.length} still to finish` : "",
    ].filter(Boolean).join(" · ");
    document.getElementById("compare-legend").replaceChildren(
      ...this.runs.map((r) =>
        el(
          "span",
          { class: "legend-item", dataset: { scanId: r.id, status: r.status }, title: `run ${r.id}` },
          el("span", { class: "legend-swatch", style: `background:${runColor(r)}` }),
          runName(r),
          " ",
          el("span", { class: "badge", dataset: { status: r.status } }, r.status),
        ),
      ),
    );
    if (empty) return;
    this._renderVerdict();

    showBand(this.aswChart, this.runs[0], "compare-band", "rgba(63, 185, 80, 0.13)");
    this.aswChart.setSeries(
      this.runs.map((r) => ({
        name: runName(r),
        color: runColor(r),
        xs: r.trace.map((f) => (this.x === "index" ? f.index : f.stage_mm)),
        ys: r.trace.map((f) => f.asw_px),
        width: 1.3,
      })),
    );
    const metric = (r, key) => {
      const v = r.metrics?.[key];
      return v === null || v === undefined ? null : Number(v);
    };
    // Bars: each run's label (Ta, Tb, ...) or the part of its name that differs, else
    // its number in the legend (charts.js); wider charts as runs are added.
    const shorts = shortNames(this.runs.map((r) => runName(r)));
    document.querySelector("#compare-body .bar-grid").style.setProperty(
      "--bar-min", `${Math.max(160, 44 * this.runs.length + 56)}px`);
    const items = (key, fallback) =>
      this.runs.map((r, i) => ({ label: r.label || shorts[i], short: shorts[i], value: metric(r, key) ?? (fallback ? fallback(r) : null), color: runColor(r) }));
    this.bars.reff.setItems(items("R_eff"));
    this.bars.rin.setItems(items("R_in"));
    this.bars.points.setItems(items("points", (r) => r.points));
    this.bars.holes.setItems(items("holes"));
    this.bars.rmse.setItems(items("truth_rmse_mm"));
    this._renderTable(metric);
  }

  /** The verdict once every run has ended (GET /api/compare `verdict`), at the top. */
  _renderVerdict() {
    const box = document.getElementById("compare-verdict");
    const v = this.verdict;
    box.hidden = !v;
    if (!v) return;
    const picked = this.runs.find((r) => r.id === v.pick);
    box.dataset.pick = v.pick ?? "";
    document.getElementById("compare-verdict-head").textContent = picked
      ? `Pick ${runName(picked)}.` : "No clear winner.";
    document.getElementById("compare-verdict-text").textContent = v.text;
  }

  _renderTable(metric) {
    const table = document.getElementById("compare-table");
    table.querySelector("thead").replaceChildren(
      el("tr", {}, el("th", {}, "metric"), ...this.runs.map((r) =>
        el("th", { class: "num", style: `color:${runColor(r)}` }, runName(r)))),
    );
    const rows = [
      el("tr", {}, el("td", {}, "mode"), ...this.runs.map((r) =>
        el("td", { class: "num" }, modeText(r)))),
      el("tr", {}, el("td", {}, "status"), ...this.runs.map((r) =>
        el("td", { class: "num" }, el("span", { class: "badge", dataset: { status: r.status } }, r.status)))),
      ...METRIC_ROWS.map(([key, label, digits]) =>
        el("tr", { dataset: { metric: key } }, el("td", {}, label), ...this.runs.map((r) => {
          const v = metric(r, key) ?? (key === "points" ? r.points : key === "frames" ? r.frames : null);
          return el("td", { class: "num" }, digits === 0 ? fmtInt(v) : fmt(v, digits));
        }))),
    ];
    table.querySelector("tbody").replaceChildren(...rows);
  }

  async _show3d(layout) {
    if (!this.show3d || this.ids.length === 0) return;
    try {
      await this.show3d(this.ids, layout);
    } catch (err) {
      showError("Showing the runs in the 3D view failed", err);
    }
  }
}
