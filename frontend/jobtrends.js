// History's per-job results over runs: for the chosen inspection job, one trend chart
// per measured value (tool.value) with its nominal and limits (trend.js), how many of
// its runs were OK and NG, and its results CSV (one row per run, a column per value).

import { api, el, showError } from "./api.js";
import { drawTrend, limitsOf, seriesOf, valueKeys } from "./trend.js";

const CHART_W = 300;
const CHART_H = 120;

export class JobTrends {
  constructor() {
    this.select = document.getElementById("history-job");
    this.csv = document.getElementById("history-job-csv");
    this.box = document.getElementById("history-trends");
    this.note = document.getElementById("history-job-note");
    this.select.addEventListener("change", () => this.show());
    this.known = [];
  }

  async refresh() {
    try {
      const jobs = await api.get("/api/jobs");
      this.known = jobs.data;
    } catch (err) {
      showError("Loading the jobs failed", err);
      return;
    }
    const chosen = this.select.value;
    this.select.replaceChildren(el("option", { value: "" }, "–"),
      ...this.known.map((job) => el("option", { value: job.id }, `${job.name} (${job.part})`)));
    document.getElementById("history-jobs").hidden = this.known.length === 0;
    const keep = this.known.some((job) => job.id === chosen);
    this.select.value = keep ? chosen : this.known.length ? this.known[this.known.length - 1].id : "";
    await this.show();
  }

  async show() {
    const job = this.known.find((j) => j.id === this.select.value);
    this.csv.hidden = !job;
    if (!job) {
      this.box.replaceChildren();
      this.note.textContent = "";
      return;
    }
    this.csv.href = `/api/jobs/${job.id}/results.csv`;
    this.csv.download = `${job.name}-results.csv`;
    let answer;
    try {
      answer = await api.get(`/api/jobs/${job.id}/results`);
    } catch (err) {
      showError("Loading the job's results failed", err);
      return;
    }
    if (this.select.value !== job.id) return; // another job was chosen meanwhile
    const runs = answer.data.filter((r) => r.measured_at);
    const ok = runs.filter((r) => r.ok).length;
    this.note.textContent = `${runs.length} measured run${runs.length === 1 ? "" : "s"}: ${ok} OK, ${runs.length - ok} NG`;
    this.box.replaceChildren(...valueKeys(runs).map((key) => {
      const [name, value] = key.split("|");
      const canvas = el("canvas", { width: CHART_W, height: CHART_H, dataset: { value: `${name}.${value}` },
        "aria-label": `${name}.${value} over the job's runs, with its limits` });
      drawTrend(canvas, seriesOf(runs, name, value), limitsOf(job, name, value), `${name}.${value}`);
      return canvas;
    }));
  }
}
