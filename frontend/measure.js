// Inspect: inspection jobs (docs/measure.md). A job file is edited as JSON, imported
// from and exported to a file, kept in the workstation (POST /api/jobs), run (POST
// /api/jobs/{id}/runs: a scan through the queue, measured when it ends), and its runs'
// results shown with the job's OK/NG; results.csv has one row per run.

import { api, el, fmt, showError } from "./api.js";

const POLL_MS = 1000;
const MAP_WIDTH = 640; // the height map's largest size on the page, px
const MAP_HEIGHT = 400;

export class InspectView {
  constructor() {
    this.text = document.getElementById("job-json");
    this.list = document.getElementById("job-list");
    this.banner = document.getElementById("job-banner");
    this.body = document.querySelector("#job-results tbody");
    this.csv = document.getElementById("job-csv");
    this.timer = null;
    document.getElementById("job-save").addEventListener("click", () => this.save());
    document.getElementById("job-run").addEventListener("click", () => this.run());
    document.getElementById("job-export").addEventListener("click", () => this.exportFile());
    document.getElementById("job-import").addEventListener("change", (ev) => this.importFile(ev));
    this.list.addEventListener("change", () => this.choose());
    this.trendSelect = document.getElementById("trend-value");
    this.trendSelect.addEventListener("change", () => this.trend());
    this.runs = [];
    this.map = new MapDraw(document.getElementById("job-map"), (region) => this.drawn(region));
  }

  /** A region drawn on the height map: a tool of the chosen type in the job, measured at
   * once on the run the map shows (POST /api/scans/{id}/measure: nothing stored). */
  async drawn(region) {
    let job;
    try {
      job = this.parsed();
    } catch (err) {
      showError("Drawing a tool failed", err);
      return;
    }
    const type = document.getElementById("draw-type").value;
    const names = new Set((job.tools || []).map((tool) => tool.name));
    let n = 1;
    while (names.has(`drawn_${n}`)) n += 1;
    const tool = { name: `drawn_${n}`, type, region };
    if (type === "angle") tool.axis = "x";
    job.tools = [...(job.tools || []), tool];
    this.text.value = JSON.stringify(job, null, 2);
    await this.preview(job);
  }

  async preview(job) {
    if (!this.map.scanId) return;
    try {
      const res = await api.post(`/api/scans/${this.map.scanId}/measure`, job);
      const list = document.getElementById("job-preview");
      list.replaceChildren(...res.tools.map((t) => el("li", { dataset: { tool: t.name } }, `${t.name}: `,
        t.error ? `error: ${t.error}`
          : Object.entries(t.values).map(([k, v]) => `${k} ${fmt(v, 4)} ${t.units[k]}`).join(", "))));
      this.map.regions = job.tools.filter((tool) => tool.region && !tool.anchor).map((tool) => tool.region);
      this.map.draw();
    } catch (err) {
      showError("Measuring the drawn tool failed", err);
    }
  }

  async refresh() {
    try {
      const jobs = await api.get("/api/jobs");
      const chosen = this.list.value;
      this.list.replaceChildren(
        ...jobs.data.map((job) => el("option", { value: job.id }, `${job.name} (${job.part})`)),
      );
      this.jobs = jobs.data;
      if (chosen) this.list.value = chosen;
      this.choose();
    } catch (err) {
      showError("Loading the jobs failed", err);
    }
  }

  current() {
    return (this.jobs || []).find((job) => job.id === this.list.value) || null;
  }

  choose() {
    const job = this.current();
    document.getElementById("job-run").disabled = !job;
    this.csv.hidden = !job;
    if (!job) return;
    this.csv.href = `/api/jobs/${job.id}/results.csv`;
    this.text.value = JSON.stringify(
      { name: job.name, part: job.part, scan: job.scan, tools: job.tools }, null, 2);
    this.showResults();
  }

  parsed() {
    try {
      return JSON.parse(this.text.value);
    } catch (err) {
      throw new Error(`the job is not valid JSON (${err.message})`);
    }
  }

  async save() {
    try {
      const job = await api.post("/api/jobs", this.parsed());
      await this.refresh();
      this.list.value = job.id;
      this.choose();
    } catch (err) {
      showError("Saving the job failed", err);
    }
  }

  async run() {
    const job = this.current();
    if (!job) return;
    try {
      await api.post(`/api/jobs/${job.id}/runs`);
      this.showResults();
    } catch (err) {
      showError("Running the job failed", err);
    }
  }

  exportFile() {
    let job;
    try {
      job = this.parsed();
    } catch (err) {
      showError("Exporting the job failed", err);
      return;
    }
    const blob = new Blob([JSON.stringify(job, null, 2) + "\n"], { type: "application/json" });
    const a = el("a", { href: URL.createObjectURL(blob), download: `${job.name || "job"}.json` });
    document.body.append(a);
    a.click();
    a.remove();
  }

  async importFile(ev) {
    const file = ev.target.files[0];
    if (!file) return;
    this.text.value = await file.text();
    ev.target.value = "";
    this.list.value = "";
    this.choose();
  }

  async showResults() {
    clearTimeout(this.timer);
    const job = this.current();
    if (!job) return;
    let results;
    try {
      results = await api.get(`/api/jobs/${job.id}/results`);
    } catch (err) {
      showError("Loading the job's results failed", err);
      return;
    }
    this.render(results.data);
    const done = results.data.filter((r) => r.status === "finished" && r.measured_at);
    if (done.length) this.showMap(done[done.length - 1].run_id, job);
    if (results.data.some((r) => !r.measured_at)) {
      this.timer = setTimeout(() => this.showResults(), POLL_MS);
    }
  }

  async showMap(scanId, job) {
    if (this.map.scanId === scanId) return;
    try {
      const m = await api.get(`/api/scans/${scanId}/heightmap`);
      this.map.show(scanId, m, job.tools.filter((tool) => tool.region && !tool.anchor).map((tool) => tool.region));
      for (const fmt of ["tiff", "csv"]) {
        const link = document.getElementById(`map-${fmt}`);
        link.href = `/api/scans/${scanId}/heightmap.${fmt}`;
        link.download = `heightmap-${scanId.slice(0, 8)}.${fmt}`;
        link.hidden = false;
      }
      document.getElementById("job-map-note").textContent =
        `run ${scanId.slice(0, 8)}: drag on the map to draw a tool's region`;
    } catch (err) {
      showError("Loading the height map failed", err);
    }
  }

  /** The chosen value over the job's measured runs, with its nominal and limits. */
  trend() {
    const job = this.current();
    const canvas = document.getElementById("job-trend-chart");
    const ctx = canvas.getContext("2d");
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    const key = this.trendSelect.value;
    if (!job || !key) return;
    const [name, value] = key.split("|");
    const tool = job.tools.find((x) => x.name === name) || {};
    const nominal = (tool.nominal || {})[value];
    const tol = (tool.tolerance || {})[value];
    const ys = this.runs.map((r) => {
      const found = r.tools.find((t) => t.name === name);
      return found && value in found.values ? found.values[value] : null;
    });
    const limits = nominal === undefined || !tol ? [] : [nominal + tol[0], nominal, nominal + tol[1]];
    const all = [...ys.filter((y) => y !== null), ...limits];
    canvas.dataset.points = String(ys.filter((y) => y !== null).length);
    canvas.dataset.limits = limits.join(",");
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
    ctx.fillStyle = "#4fc3f7";
    ctx.strokeStyle = "#4fc3f7";
    ctx.beginPath();
    ys.forEach((y, i) => {
      if (y === null) return;
      ctx.lineTo(px(i), py(y));
    });
    ctx.stroke();
    ys.forEach((y, i) => {
      if (y !== null) ctx.fillRect(px(i) - 3, py(y) - 3, 6, 6);
    });
    ctx.fillStyle = "#ccc";
    ctx.font = "11px sans-serif";
    ctx.fillText(`${fmt(hi, 4)}`, 2, 12);
    ctx.fillText(`${fmt(lo, 4)}`, 2, H - 2);
  }

  trendChoices(job) {
    const keys = [];
    for (const r of this.runs) {
      for (const t of r.tools) for (const k of Object.keys(t.values)) keys.push(`${t.name}|${k}`);
    }
    const unique = [...new Set(keys)];
    const chosen = this.trendSelect.value;
    this.trendSelect.replaceChildren(...unique.map((k) => el("option", { value: k }, k.replace("|", "."))));
    const firstWithNominal = unique.find((k) => {
      const [name, value] = k.split("|");
      const tool = job.tools.find((x) => x.name === name);
      return tool && tool.nominal && value in tool.nominal;
    });
    this.trendSelect.value = unique.includes(chosen) ? chosen : firstWithNominal || unique[0] || "";
  }

  render(runs) {
    this.runs = runs.filter((r) => r.measured_at);
    const job = this.current();
    if (job) {
      this.trendChoices(job);
      this.trend();
    }
    this.body.replaceChildren(...runs.map((r) => this.row(r)));
    const last = runs.length ? runs[runs.length - 1] : null;
    const verdict = !last ? "" : !last.measured_at ? "measuring…" : last.ok ? "OK" : "NG";
    this.banner.textContent = verdict;
    this.banner.className = `job-banner ${verdict === "OK" ? "ok" : verdict === "NG" ? "ng" : ""}`;
    this.banner.dataset.run = last ? last.run_id : "";
  }

  row(r) {
    const tools = r.tools.map((t) => el("li", {},
      `${t.name}: `,
      t.error ? `error: ${t.error}`
        : Object.entries(t.values).map(([k, v]) => `${k} ${fmt(v, 4)} ${t.units[k]}`).join(", "),
      t.ok === true ? " OK" : t.ok === false ? " NG" : ""));
    const verdict = !r.measured_at ? r.status : r.ok ? "OK" : "NG";
    return el("tr", { dataset: { run: r.run_id } },
      el("td", {}, r.run_id.slice(0, 8)), el("td", {}, r.status),
      el("td", { class: !r.measured_at ? null : r.ok ? "ok" : "ng" }, verdict),
      el("td", {}, r.error ? r.error : el("ul", { class: "tool-values" }, tools)));
  }
}

/** The height map of one run on a canvas (gray by height, rows along y downwards),
 * the job's regions on it, and a region drawn by dragging (mm, part frame). */
class MapDraw {
  constructor(canvas, onRegion) {
    this.canvas = canvas;
    this.onRegion = onRegion;
    this.scanId = null;
    this.regions = [];
    this.drag = null;
    canvas.addEventListener("mousedown", (ev) => {
      if (this.scanId) this.drag = { a: this.mm(ev), b: this.mm(ev) };
    });
    canvas.addEventListener("mousemove", (ev) => {
      if (!this.drag) return;
      this.drag.b = this.mm(ev);
      this.draw();
    });
    canvas.addEventListener("mouseup", (ev) => {
      if (!this.drag) return;
      const { a } = this.drag;
      const b = this.mm(ev);
      this.drag = null;
      const r1 = (v) => Math.round(v * 10) / 10;
      const region = { x_mm: [r1(Math.min(a[0], b[0])), r1(Math.max(a[0], b[0]))],
                       y_mm: [r1(Math.min(a[1], b[1])), r1(Math.max(a[1], b[1]))] };
      this.draw();
      if (region.x_mm[1] > region.x_mm[0] && region.y_mm[1] > region.y_mm[0]) this.onRegion(region);
    });
  }

  show(scanId, m, regions) {
    this.scanId = scanId;
    this.m = m;
    this.regions = regions;
    const scale = Math.min(MAP_WIDTH / m.nx, MAP_HEIGHT / m.ny);
    this.scale = scale;
    this.canvas.width = Math.max(1, Math.round(m.nx * scale));
    this.canvas.height = Math.max(1, Math.round(m.ny * scale));
    const img = new ImageData(m.nx, m.ny);
    const [lo, hi] = m.z_range_mm;
    for (let i = 0; i < m.ny; i++) {
      for (let j = 0; j < m.nx; j++) {
        const z = m.z_mm[i][j];
        const g = z === null ? 0 : Math.round(40 + 215 * (z - lo) / Math.max(hi - lo, 1e-9));
        const k = 4 * (i * m.nx + j);
        img.data[k] = g; img.data[k + 1] = g; img.data[k + 2] = g; img.data[k + 3] = 255;
      }
    }
    this.bitmap = document.createElement("canvas");
    this.bitmap.width = m.nx;
    this.bitmap.height = m.ny;
    this.bitmap.getContext("2d").putImageData(img, 0, 0);
    Object.assign(this.canvas.dataset, { x0: m.x0_mm, y0: m.y0_mm, mmPx: scale / m.cell_mm, scan: scanId });
    this.draw();
  }

  /** The part-frame (x, y) in mm under a mouse event. */
  mm(ev) {
    const box = this.canvas.getBoundingClientRect();
    const px = (ev.clientX - box.left) * this.canvas.width / box.width;
    const py = (ev.clientY - box.top) * this.canvas.height / box.height;
    const per = this.scale / this.m.cell_mm;
    return [this.m.x0_mm + px / per, this.m.y0_mm + py / per];
  }

  draw() {
    const ctx = this.canvas.getContext("2d");
    ctx.clearRect(0, 0, this.canvas.width, this.canvas.height);
    if (!this.m) return;
    ctx.imageSmoothingEnabled = false;
    ctx.drawImage(this.bitmap, 0, 0, this.m.nx * this.scale, this.m.ny * this.scale);
    const per = this.scale / this.m.cell_mm;
    const box = (reg, colour) => {
      ctx.strokeStyle = colour;
      ctx.lineWidth = 2;
      ctx.strokeRect((reg.x_mm[0] - this.m.x0_mm) * per, (reg.y_mm[0] - this.m.y0_mm) * per,
        (reg.x_mm[1] - reg.x_mm[0]) * per, (reg.y_mm[1] - reg.y_mm[0]) * per);
    };
    for (const reg of this.regions) box(reg, "#4fc3f7");
    if (this.drag) {
      const [a, b] = [this.drag.a, this.drag.b];
      box({ x_mm: [Math.min(a[0], b[0]), Math.max(a[0], b[0])],
            y_mm: [Math.min(a[1], b[1]), Math.max(a[1], b[1])] }, "#ffb300");
    }
  }
}
