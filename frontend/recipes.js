// Recipes: run setups saved under a name per part (GET/POST /api/recipes, DELETE
// /api/recipes/{id}), and the last form, kept in this browser across reloads.

import { api, el, showError } from "./api.js";
import { FormError } from "./setup.js";

const FORM_KEY = "stripescan.form";
/** The inputs a setup fills, by id; the radios `mode`, `motion` and `stage` besides. */
const FIELDS = ["exposure-ms", "exposures", "controller", "step-mm", "speed-mm-s", "asw-method",
  "label", "start-mm", "stop-mm", "band-lo", "band-hi", "target-px", "adapt-speed", "out-of-band",
  "keep-frames", "step-deg", "start-deg", "stop-deg"];
/** Fields whose meaning depends on the part (its range, the stage it sits on): restored
 * only for the same part. */
const PART_FIELDS = new Set(["step-mm", "start-mm", "stop-mm", "stage", "step-deg", "start-deg", "stop-deg"]);

/** The form's inputs as they stand (text as typed, boxes as ticked). */
export function snapshot(form) {
  const values = {};
  for (const id of FIELDS) {
    const input = form.querySelector(`#${id}`);
    if (input) values[id] = input.type === "checkbox" ? input.checked : input.value;
  }
  return { mode: form.elements.mode.value, motion: form.elements.motion.value,
    stage: form.elements.stage?.value ?? "linear", values };
}

/** Put a snapshot back into the form (``skip``: ids left as they are; "stage" the
 * stage radios). A snapshot kept before the turntable came has no stage: left as is. */
export function restore(form, { mode, motion, stage, values }, skip = new Set()) {
  const radios = [["mode", mode], ["motion", motion]];
  if (stage && !skip.has("stage")) radios.push(["stage", stage]);
  for (const [name, value] of radios) {
    const radio = form.querySelector(`input[name="${name}"][value="${value}"]`);
    if (radio) radio.checked = true;
  }
  for (const [id, value] of Object.entries(values ?? {})) {
    const input = form.querySelector(`#${id}`);
    if (!input || skip.has(id)) continue;
    if (input.type === "checkbox") input.checked = Boolean(value);
    else if (input.tagName !== "SELECT" || [...input.options].some((o) => o.value === value)) input.value = value;
  }
  form.dispatchEvent(new Event("change"));
}

/** A recipe's setup (ScanCreate) as a form snapshot. */
export function setupSnapshot(body) {
  const text = (v) => (v === null || v === undefined ? "" : String(v));
  return {
    mode: body.mode,
    motion: body.speed_mm_s === null || body.speed_mm_s === undefined ? "step" : "continuous",
    stage: body.stage ?? "linear",
    values: {
      "exposure-ms": text(body.exposure_ms), exposures: text(body.exposures),
      controller: body.controller,
      // a continuous or turntable setup has no profile step: the form keeps its own
      ...(body.step_mm !== null && body.step_mm !== undefined ? { "step-mm": text(body.step_mm) } : {}),
      "speed-mm-s": text(body.speed_mm_s ?? 10), "asw-method": body.asw_method,
      label: text(body.label), "start-mm": text(body.start_mm), "stop-mm": text(body.stop_mm),
      // a setup without a band or set point takes the sensor's: the form keeps its own
      ...(body.band_px ? { "band-lo": text(body.band_px[0]), "band-hi": text(body.band_px[1]) } : {}),
      ...(body.target_px !== null && body.target_px !== undefined ? { "target-px": text(body.target_px) } : {}),
      "adapt-speed": Boolean(body.adapt_speed),
      "out-of-band": body.out_of_band ?? "retake", "keep-frames": Boolean(body.keep_frames),
      // a turn's degrees; a linear setup leaves the part's own step on the form
      ...(body.stage === "turntable" ? {
        "step-deg": text(body.step_deg), "start-deg": text(body.start_deg), "stop-deg": text(body.stop_deg),
      } : {}),
    },
  };
}

export class RecipesPanel {
  /**
   * @param {{setup: import("./setup.js").SetupForm, parts: import("./parts.js").PartsPanel}} opts
   */
  constructor({ setup, parts }) {
    this.setup = setup;
    this.parts = parts;
    this.recipes = [];
    this.restoring = false;
    this.ready = false; // nothing is kept before the last page's form is restored
    this.select = document.getElementById("recipe-select");
    this.name = document.getElementById("recipe-name");
    this.status = document.getElementById("recipe-status");
    this.deleteButton = document.getElementById("recipe-delete");
    this.select.addEventListener("change", () => this.load(this.select.value));
    document.getElementById("recipe-save").addEventListener("click", () => this.save());
    this.deleteButton.addEventListener("click", () => this.remove());
    const form = setup.form;
    for (const type of ["change", "input"]) form.addEventListener(type, () => this.keep());
  }

  /** Keep the form as it stands (for the next page load). */
  keep() {
    if (this.restoring || !this.ready || !this.setup.part) return;
    localStorage.setItem(FORM_KEY, JSON.stringify({ part: this.setup.part.name, ...snapshot(this.setup.form) }));
  }

  /** Put the form kept by the last page back (the part's own fields only for that part). */
  restoreKept() {
    this.ready = true;
    let kept = null;
    try {
      kept = JSON.parse(localStorage.getItem(FORM_KEY) ?? "null");
    } catch {
      kept = null;
    }
    if (!kept || !this.setup.part) return;
    this._restore(kept, kept.part === this.setup.part.name ? new Set() : PART_FIELDS);
  }

  _restore(snap, skip) {
    this.restoring = true;
    try {
      restore(this.setup.form, snap, skip);
    } finally {
      this.restoring = false;
    }
  }

  /** The selected part changed: list its recipes and keep the form. */
  async partChanged(part) {
    this.keep();
    await this.refresh(part?.name);
  }

  async refresh(partName = this.setup.part?.name) {
    if (!partName) return;
    try {
      const { data } = await api.get(`/api/recipes?part=${encodeURIComponent(partName)}`);
      if (this.setup.part?.name !== partName) return; // the operator moved on
      this.recipes = data;
    } catch (err) {
      showError("Loading the recipes failed", err);
      return;
    }
    const chosen = this.select.value;
    this.select.replaceChildren(
      el("option", { value: "" }, this.recipes.length ? "recipes…" : "no recipes for this part"),
      ...this.recipes.map((recipe) => el("option", { value: recipe.id, selected: recipe.id === chosen }, recipe.name)),
    );
    this.deleteButton.disabled = !this.select.value;
  }

  /** Fill the form from a recipe of the selected part. */
  load(recipeId) {
    this.deleteButton.disabled = !recipeId;
    const recipe = this.recipes.find((r) => r.id === recipeId);
    if (!recipe) return;
    this._restore(setupSnapshot(recipe.setup), new Set());
    this.name.value = recipe.name;
    this.status.textContent = `loaded “${recipe.name}”`;
    this.keep();
  }

  async save() {
    const name = this.name.value.trim();
    if (!name) {
      this.status.textContent = "Name the recipe first";
      this.name.focus();
      return;
    }
    let setup;
    try {
      setup = this.setup.read();
    } catch (err) {
      if (!(err instanceof FormError)) throw err;
      this.setup.showError(err);
      return;
    }
    try {
      const recipe = await api.post("/api/recipes", { name, setup });
      await this.refresh(recipe.part);
      this.select.value = recipe.id;
      this.deleteButton.disabled = false;
      this.status.textContent = `saved “${recipe.name}”`;
    } catch (err) {
      this.status.textContent = `not saved: ${err.detail ?? err.message}`;
    }
  }

  async remove() {
    const recipe = this.recipes.find((r) => r.id === this.select.value);
    if (!recipe) return;
    try {
      await api.del(`/api/recipes/${encodeURIComponent(recipe.id)}`);
    } catch (err) {
      showError(`Deleting the recipe ${recipe.name} failed`, err);
      return;
    }
    this.select.value = "";
    await this.refresh();
    this.status.textContent = `deleted “${recipe.name}”`;
  }
}
