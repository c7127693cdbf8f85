// The part chooser: thumbnails from GET /api/parts, the chosen part's material and size;
// own parts added (POST /api/parts) and deleted (DELETE /api/parts/{name}).

import { api, el, fmt, showError, showMessage } from "./api.js";

const STORE_KEY = "stripescan.part";

export class PartsPanel {
  /**
   * @param {{list: HTMLElement, details: HTMLElement, onSelect: (part: object) => void}} opts
   */
  constructor({ list, details, onSelect }) {
    this.list = list;
    this.details = details;
    this.onSelect = onSelect;
    this.parts = [];
    this.selected = null;
    list.addEventListener("keydown", (ev) => this._onKey(ev));
  }

  /** Load the parts and select the remembered one (or the first). */
  async load() {
    const { data } = await api.get("/api/parts");
    this.parts = data;
    this.list.replaceChildren(
      ...data.map((p) =>
        el(
          "button",
          {
            type: "button",
            class: "part",
            role: "option",
            "aria-selected": "false",
            title: `${p.name}: ${p.description}`,
            dataset: { part: p.name, testid: `part-${p.name}` },
            onclick: () => this.select(p.name),
          },
          el("img", { src: p.thumbnail_url, alt: `height map of ${p.name}`, loading: "lazy", width: 120, height: 90 }),
          el("span", {}, p.name.replaceAll("_", " ")),
        ),
      ),
    );
    if (data.length === 0) {
      this.list.replaceChildren(el("p", { class: "muted" }, "No parts on this workstation."));
      return;
    }
    const remembered = localStorage.getItem(STORE_KEY);
    this.select(data.some((p) => p.name === remembered) ? remembered : data[0].name);
  }

  /** The part with this name, or undefined. */
  get(name) {
    return this.parts.find((p) => p.name === name);
  }

  select(name) {
    const part = this.get(name);
    if (!part) return;
    this.selected = part;
    localStorage.setItem(STORE_KEY, name);
    for (const b of this.list.querySelectorAll(".part")) {
      const on = b.dataset.part === name;
      b.setAttribute("aria-selected", String(on));
      b.tabIndex = on ? 0 : -1;
    }
    const [sx, sy] = part.size_mm;
    const [r0, r1] = part.scan_range_mm;
    this.details.replaceChildren(
      el("dd", { class: "desc" }, part.description || part.name),
      el("dt", {}, "Part"), el("dd", { id: "part-name" }, part.name),
      el("dt", {}, "Material"), el("dd", { id: "part-material" }, part.material),
      el("dt", {}, "Size"), el("dd", { id: "part-size" }, `${fmt(sx, 0)} × ${fmt(sy, 0)} mm, ${fmt(part.height_mm, 1)} mm high`),
      el("dt", {}, "Scan range"), el("dd", {}, `${fmt(r0, 1)} – ${fmt(r1, 1)} mm, step ${fmt(part.step_mm, 2)} mm`),
      el("dt", {}, "Geometry"), el("dd", {}, part.kind),
    );
    this.onSelect(part);
  }

  _onKey(ev) {
    if (!this.selected || !["ArrowLeft", "ArrowRight", "ArrowUp", "ArrowDown"].includes(ev.key)) return;
    ev.preventDefault();
    const i = this.parts.findIndex((p) => p.name === this.selected.name);
    const step = { ArrowLeft: -1, ArrowRight: 1, ArrowUp: -3, ArrowDown: 3 }[ev.key];
    const next = this.parts[Math.min(Math.max(i + step, 0), this.parts.length - 1)];
    this.select(next.name);
    this.list.querySelector(`[data-part="${next.name}"]`)?.focus();
  }
}

/** The upload form of own parts (an STL or a height map with a material preset) and the
 * delete button of the selected own part. */
export class PartUpload {
  /**
   * @param {{panel: PartsPanel, form: HTMLFormElement, deleteButton: HTMLButtonElement,
   *          onChange?: () => void}} opts
   */
  constructor({ panel, form, deleteButton, onChange }) {
    this.panel = panel;
    this.form = form;
    this.deleteButton = deleteButton;
    this.onChange = onChange ?? (() => {});
    this.status = form.querySelector("#part-upload-status");
    form.addEventListener("submit", (ev) => {
      ev.preventDefault();
      this.submit();
    });
    deleteButton.addEventListener("click", () => this.remove());
  }

  /** Fill the material presets (ConfigPublic.materials). */
  applyConfig(cfg) {
    const select = this.form.querySelector("#part-material-preset");
    select.replaceChildren(...(cfg.materials ?? []).map((m) =>
      el("option", { value: m, selected: m === "matt_ceramic" }, m.replaceAll("_", " "))));
  }

  /** Show the delete button for an own part. */
  partChanged(part) {
    this.deleteButton.hidden = !part?.user;
  }

  /** The multipart body, or an Error saying which field is wrong. */
  _body() {
    const file = this.form.querySelector("#part-file").files[0];
    if (!file) throw new Error("Choose an STL, PNG or .npy file");
    const name = this.form.querySelector("#part-new-name").value.trim();
    if (!/^[a-z0-9_]{1,64}$/.test(name)) throw new Error("Name: lower-case letters, digits and _ only");
    const body = new FormData();
    body.append("file", file, file.name);
    body.append("name", name);
    body.append("material", this.form.querySelector("#part-material-preset").value);
    for (const [id, key] of [["#part-pitch", "pitch_mm"], ["#part-height", "height_mm"]]) {
      const text = this.form.querySelector(id).value.trim().replace(",", ".");
      if (text === "") continue;
      if (!Number.isFinite(Number(text))) throw new Error(`${key}: “${text}” is not a number`);
      body.append(key, text);
    }
    const range = this.form.querySelector("#part-range").value.trim();
    if (range) {
      const ends = range.replaceAll(",", ".").split(":").map(Number);
      if (ends.length !== 2 || !ends.every(Number.isFinite)) throw new Error("Range: start:stop in mm, e.g. 5:45");
      body.append("start_mm", String(ends[0]));
      body.append("stop_mm", String(ends[1]));
    }
    return { body, name };
  }

  async submit() {
    let body, name;
    try {
      ({ body, name } = this._body());
    } catch (err) {
      this.status.textContent = err.message;
      return;
    }
    this.status.textContent = "adding…";
    try {
      const part = await api.upload("/api/parts", body);
      localStorage.setItem(STORE_KEY, part.name);
      await this.panel.load();
      this.onChange();
    } catch (err) {
      this.status.textContent = `refused: ${err.detail ?? err.message}`;
      return;
    }
    this.form.reset();
    this.status.textContent = `added ${name}`;
    this.form.closest("details")?.removeAttribute("open");
  }

  async remove() {
    const part = this.panel.selected;
    if (!part?.user || !window.confirm(`Delete the own part ${part.name} and its recipes?`)) return;
    try {
      await api.del(`/api/parts/${encodeURIComponent(part.name)}`);
    } catch (err) {
      showError(`Deleting ${part.name} failed`, err);
      return;
    }
    localStorage.removeItem(STORE_KEY);
    await this.panel.load();
    this.onChange();
    showMessage(`Deleted the own part ${part.name}`, "info");
  }
}
