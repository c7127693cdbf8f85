// Recordings of other scanners in the workstation (docs/real_scanners.md):
// - ImportPanel: History's "Import a recording" (POST /api/imports with a zip of the
//   frames and the configuration; the answer is the finished run, or why it was refused);
// - FrameSlider: a slider under the stripe image over the frames an ended run kept
//   (GET /api/scans/{id}/frames, /frames/{index} and /frames/{index}.png), drawn by the
//   live view as its last frame is.

import { ACTIVE, api, fmt, getToken, showError } from "./api.js";
import { runName } from "./names.js";

export class ImportPanel {
  /** @param {{form: HTMLFormElement, onImported: (scan: object) => void}} opts */
  constructor({ form, onImported }) {
    this.form = form;
    this.onImported = onImported;
    this.input = form.querySelector("#import-file");
    this.button = form.querySelector("#import-btn");
    this.status = form.querySelector("#import-status");
    form.addEventListener("submit", (ev) => {
      ev.preventDefault();
      this.submit();
    });
  }

  async submit() {
    const file = this.input.files?.[0];
    if (!file) {
      this.status.textContent = "Choose a zip of the recording first (its frames and fabscan.config.json).";
      this.form.dataset.state = "error";
      return;
    }
    const body = new FormData();
    body.append("file", file, file.name);
    body.append("format", "fabscan");
    this.button.disabled = true;
    this.form.dataset.state = "busy";
    this.status.textContent = `importing ${file.name} (${(file.size / 1e6).toFixed(1)} MB): checking, then processing every frame…`;
    try {
      const run = await api.upload("/api/imports", body);
      this.form.dataset.state = "done";
      this.form.dataset.scanId = run.id;
      this.status.textContent = `imported ${runName(run)}: ${run.frames} frames, ${run.points} points`;
      this.input.value = "";
      this.onImported(run);
    } catch (err) {
      this.form.dataset.state = "error";
      this.status.textContent = `not imported: ${err.message}`;
      showError(`Importing ${file.name} failed`, err);
    } finally {
      this.button.disabled = false;
    }
  }
}

export class FrameSlider {
  /** @param {{live: object}} opts the live view, which draws the picture */
  constructor({ live }) {
    this.live = live;
    this.box = document.getElementById("frame-strip");
    this.slider = document.getElementById("frame-slider");
    this.info = document.getElementById("frame-slider-info");
    this.scanId = null;
    this.frames = [];
    this.unit = "mm";
    this.wanted = null; // the position asked for last
    this.busy = false;
    this.slider.addEventListener("input", () => this._want(Number(this.slider.value)));
  }

  /** The run the Scan view shows: a slider when it has ended and kept frames. */
  async setScan(scan) {
    const usable = scan && !ACTIVE.has(scan.status) && scan.config?.keep_frames && !scan.files_deleted_at;
    if (!usable) {
      this._hide(scan?.id ?? null);
      return;
    }
    if (scan.id === this.scanId) return;
    this._hide(scan.id);
    let res;
    try {
      res = await api.get(`/api/scans/${encodeURIComponent(scan.id)}/frames`);
    } catch {
      return; // none kept (or deleted): no slider
    }
    if (this.scanId !== scan.id || !res.count) return;
    this.frames = res.data;
    this.unit = res.stage_unit;
    this.slider.max = String(res.count - 1);
    this.slider.value = String(res.count - 1);
    this.box.hidden = false;
    this.box.dataset.count = String(res.count);
    this._label(res.count - 1);
  }

  _hide(scanId) {
    this.scanId = scanId;
    this.frames = [];
    this.box.hidden = true;
    delete this.box.dataset.count;
  }

  _label(pos) {
    const f = this.frames[pos];
    if (!f) return;
    const where = this.unit === "deg" ? `${fmt(f.stage, 1)}°` : `${fmt(f.stage, 2)} mm`;
    this.info.textContent = `kept frame ${pos + 1} of ${this.frames.length} · #${f.index} · ${where}`;
  }

  /** Draw the frame at ``pos``; moves while one loads are coalesced into the last. */
  async _want(pos) {
    this.wanted = pos;
    this._label(pos);
    if (this.busy) return;
    this.busy = true;
    try {
      while (this.wanted !== null) {
        const at = this.wanted;
        this.wanted = null;
        await this._draw(at);
      }
    } finally {
      this.busy = false;
    }
  }

  async _draw(pos) {
    const f = this.frames[pos];
    const scanId = this.scanId;
    if (!f || !scanId) return;
    const base = `/api/scans/${encodeURIComponent(scanId)}/frames/${f.index}`;
    try {
      const meta = await api.get(base);
      const token = getToken();
      const resp = await fetch(`${base}.png`, { headers: token ? { "X-Stripescan-Token": token } : {} });
      if (!resp.ok) throw new Error(`frame ${f.index}: HTTP ${resp.status}`);
      const bitmap = await createImageBitmap(await resp.blob());
      if (this.scanId !== scanId || this.live.scanId !== scanId) return;
      this.live._showPicture(meta, bitmap); // drawn as the run's last frame is (live.js)
      this.box.dataset.index = String(f.index);
    } catch (err) {
      showError(`Loading kept frame ${f.index} failed`, err);
    }
  }
}
