// The run setup form: sensible defaults, the API's limits checked before sending.

/** A field the operator has to correct; `field` is the input's id. */
export class FormError extends Error {
  constructor(field, message) {
    super(message);
    this.field = field;
  }
}

// The limits of ScanCreate (docs/api.md).
const LIMITS = {
  exposure_ms: [0.05, 50],
  step_mm: [0.02, 5],
  speed_mm_s: [0.5, 100],
  band_px: [3, 25], // strictly between the secant's 3 px prior and theta_w = 25 px
};

export class SetupForm {
  /**
   * @param {HTMLFormElement} form
   * @param {{onSubmit: (body: object) => void}} opts
   */
  constructor(form, { onSubmit }) {
    this.form = form;
    this.part = null;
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
    this._sync();
  }

  _input(id) {
    return this.form.querySelector(`#${id}`);
  }

  get mode() {
    return this.form.elements.mode.value;
  }

  get motion() {
    return this.form.elements.motion.value;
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
    this._input("controller").disabled = !adaptive;
    document.getElementById("exposure-label").textContent = adaptive ? "Start exposure (ms)" : "Exposure (ms)";
    this._input("step-mm").disabled = continuous;
    this._input("speed-mm-s").disabled = !continuous;
    this._input("adapt-speed").disabled = !(adaptive && continuous);
  }

  _number(id, { optional = false, range = null, label }) {
    const input = this._input(id);
    const text = input.value.trim();
    if (text === "") {
      if (optional) return null;
      throw new FormError(id, `${label}: enter a number`);
    }
    const v = Number(text);
    if (!Number.isFinite(v)) throw new FormError(id, `${label}: “${text}” is not a number`);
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

  /** The band and set point fields (Advanced), checked as the API checks them. */
  setPoint() {
    const lo = this._number("band-lo", { range: LIMITS.band_px, label: "Band low" });
    const hi = this._number("band-hi", { range: LIMITS.band_px, label: "Band high" });
    if (!(lo < hi)) throw new FormError("band-hi", `Band: low (${lo}) must be below high (${hi})`);
    if (lo <= LIMITS.band_px[0]) {
      throw new FormError("band-lo", `Band low: must be above ${LIMITS.band_px[0]} px, got ${lo}`);
    }
    if (hi >= LIMITS.band_px[1]) {
      throw new FormError("band-hi", `Band high: must be below theta_w = ${LIMITS.band_px[1]} px, got ${hi}`);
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
    const exposure = this._number("exposure-ms", { range: LIMITS.exposure_ms, label: "Exposure" });
    const step = continuous ? null : this._number("step-mm", { range: LIMITS.step_mm, label: "Step" });
    const speed = continuous ? this._number("speed-mm-s", { range: LIMITS.speed_mm_s, label: "Speed" }) : null;
    const { band_px, target_px } = this.setPoint();
    const label = this._input("label").value.trim();
    if (label.length > 80) throw new FormError("label", "Label: at most 80 characters");
    return {
      part: this.part.name,
      mode: adaptive ? "adaptive" : "fixed",
      exposure_ms: exposure,
      controller: this._input("controller").value,
      step_mm: step,
      speed_mm_s: speed,
      band_px,
      target_px,
      asw_method: this._input("asw-method").value,
      adapt_speed: adaptive && continuous && this._input("adapt-speed").checked,
      label: label || null,
      ...this.range(),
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
      ...this.range(),
    };
    if (this.motion === "step") body.step_mm = this._number("step-mm", { range: LIMITS.step_mm, label: "Step" });
    for (const k of ["start_mm", "stop_mm"]) if (body[k] === null) delete body[k];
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
