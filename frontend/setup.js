// The run setup form: the workstation's defaults and limits (GET /api/config), checked
// before sending as the API checks them.

import { config, el } from "./api.js";
import { parseNumber } from "./numbers.js";

/** A field the operator has to correct; `field` is the input's id. */
export class FormError extends Error {
  constructor(field, message) {
    super(message);
    this.field = field;
  }
}

// How the choices read for people; a choice not named here shows its API name.
const CHOICE_TEXT = {
  controller: { linear: "linear (paper)", secant: "secant (ours)", intensity: "intensity (auto-exposure)",
    clip_share: "clip share (ours)", well_exposed: "well exposed (ours, predicted)" },
  "asw-method": { bpnn: "BPNN", gf: "Gaussian fit" },
};

const RUN_TEXT = {
  Ta: "Ta fixed (the brightest profile's exposure)",
  Tb: "Tb fixed (the darkest profile's)",
  best_fixed: "best fixed (the most points on a sweep)",
  fixed_oracle: "fixed oracle (the lowest truth RMSE on a sweep; simulated parts)",
  intensity: "intensity auto-exposure",
  adaptive: "adaptive, linear (paper)",
  adaptive_secant: "adaptive, secant (ours)",
  multi_exposure: "multi-exposure HDR (3 per profile)",
  clip_share: "adaptive, clip share (ours)",
  well_exposed: "adaptive, well exposed (ours, predicted)",
};
/** The runs "Compare" queues until the operator ticks others (the paper's three). */
const DEFAULT_COMPARE_RUNS = ["Ta", "Tb", "adaptive"];

export class SetupForm {
  /**
   * @param {HTMLFormElement} form
   * @param {{onSubmit: (body: object) => void}} opts
   */
  constructor(form, { onSubmit }) {
    this.form = form;
    this.part = null;
    this.limits = null; // ConfigPublic.limits, once applyConfig ran
    this.error = document.getElementById("setup-error");
    form.addEventListener("change", () => this._sync());
    form.addEventListener("input", () => this._clearError());
    form.addEventListener("submit", (ev) => {
      ev.preventDefault();
      try {
        onSubmit(this.read());
      } catch (err) {
        if (!(err instanceof FormError)) throw err;
        this._showError(err);
      }
    });
    // The sensor profile's band (what a scan naming none takes) or the paper's preset,
    // both from /api/config (applyConfig).
    this.sensorSetPoint = null;
    this.paperSetPoint = null;
    for (const [id, pick] of [["sensor-band-btn", () => this.sensorSetPoint],
      ["paper-band-btn", () => this.paperSetPoint]]) {
      document.getElementById(id)?.addEventListener("click", () => {
        const point = pick();
        if (!point) return;
        this.applySetPoint(point);
        form.dispatchEvent(new Event("change"));
      });
    }
    this._sync();
  }

  /** Fill the defaults, limits and choices of the workstation (ConfigPublic). */
  applyConfig(cfg) {
    const { defaults, limits } = cfg;
    this.limits = limits;
    for (const [id, names, chosen] of [
      ["controller", cfg.controllers, defaults.controller],
      ["asw-method", cfg.asw_methods, defaults.asw_method],
    ]) {
      this._input(id).replaceChildren(
        ...names.map((n) => el("option", { value: n, selected: n === chosen }, CHOICE_TEXT[id][n] ?? n)),
      );
    }
    const exposure = this._input("exposure-ms");
    exposure.value = String(defaults.exposure_ms);
    if (defaults.out_of_band) this._input("out-of-band").value = defaults.out_of_band;
    // Text inputs (numbers.js): the limits are said in a tooltip and checked by read().
    for (const [id, range, unit] of [["exposure-ms", limits.exposure_ms, "ms"], ["step-mm", limits.step_mm, "mm"],
      ["speed-mm-s", limits.speed_mm_s, "mm/s"], ["band-lo", limits.band_px, "px"], ["band-hi", limits.band_px, "px"]]) {
      this._input(id).title = `${range[0]}–${range[1]} ${unit}; a decimal point or comma (0,5 = 0.5)`;
    }
    this._input("label").maxLength = limits.label_chars;
    this.applySetPoint({ favourite_px: defaults.target_px, band_px: defaults.band_px });
    this.sensorSetPoint = { favourite_px: defaults.target_px, band_px: defaults.band_px };
    const paper = cfg.presets?.paper;
    this.paperSetPoint = paper ? { favourite_px: paper.target_px, band_px: paper.band_px } : null;
    const runs = document.getElementById("compare-run-list");
    if (runs) {
      runs.replaceChildren(...(cfg.compare_runs ?? []).map((label) => el("label", {},
        el("input", { type: "checkbox", name: "compare-run", value: label,
                      checked: DEFAULT_COMPARE_RUNS.includes(label) }),
        el("span", {}, RUN_TEXT[label] ?? label))));
    }
  }

  /** The runs ticked under "Runs to compare", in queue order. */
  compareRuns() {
    return [...document.querySelectorAll('#compare-run-list input[name="compare-run"]:checked')]
      .map((box) => box.value);
  }

  /** The limits, or a FormError before the workstation's configuration arrived: the
   * last loaded /api/config's (a calibration activated since reloads it: its sensor's
   * exposure range and theta_w). */
  _limits() {
    const limits = config()?.limits ?? this.limits;
    if (!limits) throw new FormError("setup-form", "The workstation's limits have not loaded yet: try again");
    return limits;
  }

  /** theta_w of the active sensor profile (/api/config's theta_w_px), px. */
  _thetaW() {
    return config()?.theta_w_px ?? this._limits().band_px[1];
  }

  _input(id) {
    return this.form.querySelector(`#${id}`);
  }

  get mode() {
    return this.form.elements.mode.value;
  }

  get motion() {
    return this.turntable ? "step" : this.form.elements.motion.value;
  }

  /** The part sits on the turntable (a mesh part the operator, or its manifest, put there). */
  get turntable() {
    return Boolean(this.part?.mesh) && this.form.elements.stage.value === "turntable";
  }

  /** Show a part's defaults (its profile step and scan range). */
  setPart(part) {
    this.part = part;
    // A measured set point names its part; another part's would mislead.
    const measured = document.getElementById("setpoint-result");
    if (measured && !measured.textContent.startsWith(`${part.name}:`)) {
      measured.textContent = "";
      document.getElementById("setpoint-sweep").hidden = true;
    }
    this._input("step-mm").value = String(part.step_mm);
    // a mesh part can turn on the turntable; one whose manifest puts it there starts there
    document.getElementById("stage-field").hidden = !part.mesh;
    this.form.elements.stage.value = part.turntable ? "turntable" : "linear";
    this._input("step-deg").value = String(part.turntable?.step_deg ?? 1.8);
    for (const id of ["start-deg", "stop-deg"]) this._input(id).value = "";
    this._sync();
    const [r0, r1] = part.scan_range_mm;
    for (const [id, v] of [["start-mm", r0], ["stop-mm", r1]]) {
      const input = this._input(id);
      input.value = "";
      input.placeholder = String(v);
      input.max = String(part.size_mm[1]);
    }
    this._clearError();
  }

  _sync() {
    const adaptive = this.mode === "adaptive";
    const continuous = this.motion === "continuous";
    const multi = this.mode === "multi_exposure";
    this._input("controller").disabled = !adaptive;
    document.getElementById("exposures-field").hidden = !multi;
    document.getElementById("exposure-label").textContent = adaptive
      ? "Start exposure (ms)" : multi ? "Centre exposure (ms)" : "Exposure (ms)";
    const turntable = this.turntable;
    document.getElementById("turntable-fields").hidden = !turntable;
    for (const id of ["linear-motion", "linear-step-row", "linear-range-row"]) {
      document.getElementById(id).hidden = turntable;
    }
    this._input("step-mm").disabled = continuous;
    this._input("speed-mm-s").disabled = !continuous;
    this._input("adapt-speed").disabled = !(adaptive && continuous);
    this._input("out-of-band").disabled = !adaptive || this._input("controller").value === "intensity";
  }

  _number(id, { optional = false, range = null, label }) {
    const input = this._input(id);
    const text = input.value.trim();
    if (text === "") {
      if (optional) return null;
      throw new FormError(id, `${label}: enter a number`);
    }
    const parsed = parseNumber(text);
    if (parsed.error) throw new FormError(id, `${label}: ${parsed.error}`);
    const v = parsed.value;
    if (range && (v < range[0] || v > range[1])) {
      throw new FormError(id, `${label}: must be within ${range[0]}–${range[1]}, got ${v}`);
    }
    return v;
  }

  /** The scan-range fields, null where left empty (the part's range). */
  range() {
    const start = this._number("start-mm", { optional: true, range: [0, Infinity], label: "Scan from" });
    const stop = this._number("stop-mm", { optional: true, range: [0, Infinity], label: "Scan to" });
    const size = this.part ? this.part.size_mm[1] : Infinity;
    const lo = start ?? this.part?.scan_range_mm[0] ?? 0;
    const hi = stop ?? this.part?.scan_range_mm[1] ?? Infinity;
    if (hi > size) throw new FormError(stop === null ? "start-mm" : "stop-mm", `Scan to: the part is ${size} mm long`);
    if (hi <= lo) throw new FormError(stop === null ? "start-mm" : "stop-mm", `Scan range: ${lo} to ${hi} mm is empty`);
    return { start_mm: start, stop_mm: stop };
  }

  /** A turntable run's angles: step, and the range (null where left empty: a full turn). */
  turn() {
    const step = this._number("step-deg", { range: [0.05, 90], label: "Step" });
    const start = this._number("start-deg", { optional: true, range: [0, 359.99], label: "From" });
    const stop = this._number("stop-deg", { optional: true, range: [0, 719.99], label: "to" });
    const lo = start ?? 0;
    if (stop !== null && !(lo < stop && stop < lo + 360)) {
      throw new FormError("stop-deg", `to: must lie after ${lo} deg and less than a turn on (${lo + 360} deg), got ${stop}`);
    }
    return { stage: "turntable", step_deg: step, start_deg: start, stop_deg: stop };
  }

  /** The band and set point fields (Advanced), checked as the API checks them. */
  setPoint() {
    const limits = this._limits();
    const lo = this._number("band-lo", { range: limits.band_px, label: "Band low" });
    const hi = this._number("band-hi", { range: limits.band_px, label: "Band high" });
    if (!(lo < hi)) throw new FormError("band-hi", `Band: low (${lo}) must be below high (${hi})`);
    if (lo <= limits.band_px[0]) {
      throw new FormError("band-lo", `Band low: must be above ${limits.band_px[0]} px, got ${lo}`);
    }
    const thetaW = this._thetaW();
    if (hi >= thetaW) {
      throw new FormError("band-hi", `Band high: must be below theta_w = ${thetaW} px, got ${hi}`);
    }
    const target = this._number("target-px", { range: [lo, hi], label: "Target" });
    if (!(lo < target && target < hi)) {
      throw new FormError("target-px", `Target: must lie strictly inside the band ${lo}–${hi}, got ${target}`);
    }
    return { band_px: [lo, hi], target_px: target };
  }

  /** Put a measured set point (POST /api/setpoint) into the band and target fields. */
  applySetPoint({ favourite_px, band_px }) {
    this._input("band-lo").value = String(band_px[0]);
    this._input("band-hi").value = String(band_px[1]);
    this._input("target-px").value = String(favourite_px);
    this._clearError();
  }

  /** The ScanCreate body, or a FormError naming the first wrong field. */
  read() {
    if (!this.part) throw new FormError("part-list", "Choose a part first");
    const adaptive = this.mode === "adaptive";
    const continuous = this.motion === "continuous";
    const limits = this._limits();
    const exposure = this._number("exposure-ms", { range: limits.exposure_ms, label: "Exposure" });
    const turntable = this.turntable;
    const step = continuous || turntable ? null : this._number("step-mm", { range: limits.step_mm, label: "Step" });
    const speed = continuous ? this._number("speed-mm-s", { range: limits.speed_mm_s, label: "Speed" }) : null;
    const placement = turntable ? this.turn()
      : { ...this.range(), ...(this.part.mesh ? { stage: "linear" } : {}) };
    const { band_px, target_px } = this.setPoint();
    const label = this._input("label").value.trim();
    if (label.length > limits.label_chars) {
      throw new FormError("label", `Label: at most ${limits.label_chars} characters`);
    }
    return {
      part: this.part.name,
      mode: this.mode,
      exposure_ms: exposure,
      exposures: Number(this._input("exposures").value),
      controller: this._input("controller").value,
      step_mm: step,
      speed_mm_s: speed,
      band_px,
      target_px,
      asw_method: this._input("asw-method").value,
      adapt_speed: adaptive && continuous && this._input("adapt-speed").checked,
      out_of_band: this._input("out-of-band").value,
      keep_frames: this._input("keep-frames").checked,
      label: label || null,
      ...placement,
    };
  }

  /** What POST /api/compare takes from this form: part, controller, step, range, method,
   * band and set point. */
  readCompare() {
    if (!this.part) throw new FormError("part-list", "Choose a part first");
    const body = {
      part: this.part.name,
      controller: this._input("controller").value,
      asw_method: this._input("asw-method").value,
      ...this.setPoint(),
    };
    if (this.turntable) {  // every run a full turn at the form's step
      body.stage = "turntable";
      body.step_deg = this.turn().step_deg;
    } else {
      Object.assign(body, this.range(), this.part.mesh ? { stage: "linear" } : {});
      if (this.motion === "step") body.step_mm = this._number("step-mm", { range: this._limits().step_mm, label: "Step" });
      for (const k of ["start_mm", "stop_mm"]) if (body[k] === null) delete body[k];
    }
    const runs = this.compareRuns();
    if (document.getElementById("compare-run-list")?.childElementCount) {
      if (!runs.length) throw new FormError("compare-run-list", "Tick at least one run to compare");
      body.runs = runs;
    }
    return body;
  }

  /** Show a FormError beside the form and focus the field. */
  showError(err) {
    this._showError(err);
  }

  _showError(err) {
    this.error.textContent = err.message;
    const input = document.getElementById(err.field);
    if (input && typeof input.focus === "function") {
      if (input.closest("details")) input.closest("details").open = true;
      input.focus();
    }
  }

  _clearError() {
    this.error.textContent = "";
  }
}
