// Inspect: inspection jobs (docs/measure.md). A job file is edited as JSON, imported
// from and exported to a file, kept in the workstation (POST /api/jobs), run (POST
// /api/jobs/{id}/runs: a scan through the queue, measured when it ends), and its runs'
// results shown with the job's OK/NG; results.csv has one row per run.

import { api, el, fmt, showError } from "./api.js";
import { MapDraw } from "./mapdraw.js";
import { ProfilePlot } from "./profileplot.js";
import { drawTrend, limitsOf, seriesOf, valueKeys } from "./trend.js";

const POLL_MS = 1000;

/** The tools of a job the map draws and edits: those with a region, two regions (a
 * step's, named TOOL#0 and TOOL#1) or a section of their own (an anchored tool's place
 * is relative to its anchor). */
function shapesOf(job) {
  return (job.tools || []).filter((tool) => !tool.anchor).flatMap((tool) => {
    if (tool.region) return [{ name: tool.name, region: tool.region }];
    if (tool.section) return [{ name: tool.name, section: tool.section }];
    if (Array.isArray(tool.regions)) {
      return tool.regions.filter((reg) => reg && reg.x_mm && reg.y_mm)
        .map((region, i) => ({ name: `${tool.name}#${i}`, region }));
    }
    return [];
  });
}

/** A tool with the shape the map gave one of its places (TOOL#i: its i-th region). */
function reshaped(tool, name, shape) {
  if (name !== tool.name) {
    const regions = [...tool.regions];
    regions[Number(name.split("#").pop())] = shape.region;
    return { ...tool, regions };
  }
  const rest = { ...tool };
  delete rest.region;
  delete rest.section;
  return { ...rest, ...shape };
}

const valuesText = (t) => (t.error ? `error: ${t.error}`
  : Object.entries(t.values).map(([k, v]) => `${k} ${fmt(v, 4)} ${t.units[k]}`).join(", "));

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
    this.text.addEventListener("change", () => this.typed());
    this.trendSelect = document.getElementById("trend-value");
    this.trendSelect.addEventListener("change", () => this.trend());
    this.runs = [];
    this.drawType = document.getElementById("draw-type");
    this.map = new MapDraw(document.getElementById("job-map"), {
      kind: () => this.drawType.selectedOptions[0].dataset.shape || "region",
      onDraw: (shape) => this.drawn(shape),
      onEdit: (name, shape) => this.edited(name, shape),
      onPick: (name) => this.pick(name),
      readout: document.getElementById("job-cursor"),
    });
    this.profile = new ProfilePlot(document.getElementById("job-profile"),
      document.getElementById("job-profile-cursor"));
    this.previewed = [];
  }

  /** A region or section drawn on the height map: a tool of the chosen type in the job,
   * measured at once on the run the map shows (POST /api/scans/{id}/measure: nothing
   * stored). */
  async drawn(shape) {
    let job;
    try {
      job = this.parsed();
    } catch (err) {
      showError("Drawing a tool failed", err);
      return;
    }
    const type = this.drawType.value.replace(/_section$/, "");
    const names = new Set((job.tools || []).map((tool) => tool.name));
    let n = 1;
    while (names.has(`drawn_${n}`)) n += 1;
    const tool = { name: `drawn_${n}`, type, ...shape };
    if (type === "angle") tool.axis = shape.section && !Array.isArray(shape.section.x_mm) ? "y" : "x";
    job.tools = [...(job.tools || []), tool];
    this.text.value = JSON.stringify(job, null, 2);
    this.map.picked = tool.name;
    await this.preview(job);
  }

  /** A tool moved or resized on the map: its new region or section in the job. */
  async edited(name, shape) {
    let job;
    try {
      job = this.parsed();
    } catch (err) {
      showError("Moving the tool failed", err);
      return;
    }
    job.tools = job.tools.map((tool) => (tool.name === name || name.startsWith(`${tool.name}#`)
      ? reshaped(tool, name, shape) : tool));
    this.text.value = JSON.stringify(job, null, 2);
    await this.preview(job);
  }

  /** The job's JSON edited by hand: measured at once on the map's run, its tools drawn. */
  async typed() {
    if (!this.map.scanId) return;
    let job;
    try {
      job = this.parsed();
    } catch {
      return; // half typed: measured once it parses
    }
    await this.preview(job);
  }

  pick(name) {
    this.map.picked = name;
    this.map.draw();
    this.showProfile();
  }

  async preview(job) {
    if (!this.map.scanId) return;
    try {
      const res = await api.post(`/api/scans/${this.map.scanId}/measure`, job);
      this.previewed = res.tools;
      const list = document.getElementById("job-preview");
      list.replaceChildren(...res.tools.map((t) => el("li", {
        dataset: { tool: t.name }, class: t.profile ? "has-profile" : null,
        onclick: () => this.pick(t.name),
      }, `${t.name}: `, valuesText(t), t.error ? "" : ` (${t.points} points)`,
        t.ok === true ? " OK" : t.ok === false ? " NG" : "")));
      const verdict = document.getElementById("job-preview-verdict");
      verdict.textContent = `on run ${this.map.scanId.slice(0, 8)}: ${res.ok ? "OK" : "NG"}`;
      verdict.className = `job-banner ${res.ok ? "ok" : "ng"}`;
      verdict.dataset.ok = String(res.ok);
      this.map.setShapes(shapesOf(job));
      this.showProfile();
    } catch (err) {
      showError("Measuring the drawn tool failed", err);
    }
  }

  /** The profile of the picked section tool (else the first one) with its marks. */
  showProfile() {
    const sections = this.previewed.filter((t) => t.profile);
    const tool = sections.find((t) => t.name === this.map.picked) || sections[0] || null;
    this.profile.show(tool);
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
      let shown = job;
      try {
        shown = this.parsed();
      } catch {
        // the text is being edited: the saved job's tools
      }
      this.map.show(scanId, m, shapesOf(shown));
      for (const fmt of ["tiff", "csv"]) {
        const link = document.getElementById(`map-${fmt}`);
        link.href = `/api/scans/${scanId}/heightmap.${fmt}`;
        link.download = `heightmap-${scanId.slice(0, 8)}.${fmt}`;
        link.hidden = false;
      }
      document.getElementById("job-map-note").textContent =
        `run ${scanId.slice(0, 8)}: drag on the map to draw a tool; drag a tool to move it, its edge or end to resize it`;
      await this.preview(shown);
    } catch (err) {
      showError("Loading the height map failed", err);
    }
  }

  /** The chosen value over the job's measured runs, with its nominal and limits. */
  trend() {
    const job = this.current();
    const canvas = document.getElementById("job-trend-chart");
    const key = this.trendSelect.value;
    if (!job || !key) {
      drawTrend(canvas, [], []);
      return;
    }
    const [name, value] = key.split("|");
    drawTrend(canvas, seriesOf(this.runs, name, value), limitsOf(job, name, value));
  }

  trendChoices(job) {
    const unique = valueKeys(this.runs);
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
    const tools = r.tools.map((t) => el("li", {}, `${t.name}: `, valuesText(t),
      t.ok === true ? " OK" : t.ok === false ? " NG" : ""));
    const verdict = !r.measured_at ? r.status : r.ok ? "OK" : "NG";
    return el("tr", { dataset: { run: r.run_id } },
      el("td", {}, r.run_id.slice(0, 8)), el("td", {}, r.status),
      el("td", { class: !r.measured_at ? null : r.ok ? "ok" : "ng" }, verdict),
      el("td", {}, r.error ? r.error : el("ul", { class: "tool-values" }, tools)));
  }
}
