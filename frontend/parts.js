// The part chooser: thumbnails from GET /api/parts, the chosen part's material and size.

import { api, el, fmt } from "./api.js";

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
