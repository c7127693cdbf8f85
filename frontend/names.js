// One name and one colour per run, wherever it appears (run bar, History, Compare, and
// the 3D view's run list, which backend/stripescan/runnames.py names the same way).
// No imports: the colour is tested against the Python one by running this module in node.

/** Distinct run colours (Tableau 10), the list of runnames.RUN_PALETTE. */
export const RUN_COLORS = [
  "#4e79a7", "#f28e2b", "#59a14f", "#e15759", "#76b7b2",
  "#edc948", "#b07aa1", "#ff9da7", "#9c755f", "#bab0ac",
];

/** 32-bit FNV-1a of a string's UTF-16 code units (runnames.fnv1a). */
export function fnv1a(text) {
  let h = 0x811c9dc5;
  for (let i = 0; i < text.length; i += 1) {
    h ^= text.charCodeAt(i);
    h = Math.imul(h, 0x01000193) >>> 0;
  }
  return h >>> 0;
}

/** A run's colour, fixed by its id: the same in a live comparison, History and 3D. */
export function runColor(scanOrId) {
  const id = typeof scanOrId === "string" ? scanOrId : scanOrId?.id ?? "";
  return RUN_COLORS[fnv1a(id) % RUN_COLORS.length];
}

function fixed(value, digits) {
  const v = Number(value);
  return Number.isFinite(v) ? v.toFixed(digits) : "–";
}

/** What a run does: "fixed", "adaptive linear", "multi-exposure ×3". */
export function modeName(scan) {
  if (scan.mode === "fixed") return "fixed";
  if (scan.mode === "multi_exposure") return `multi-exposure ×${scan.config?.exposures ?? "?"}`;
  return `adaptive ${scan.controller ?? "?"}`;
}

/** A run's step between profiles as text ("0.50 mm", or "default step"); a run in
 * continuous motion is named by its speed ("5.00 mm/s"). */
export function stepName(scan) {
  if (scan?.config?.motion === "rotary") {
    const deg = scan.config.step_deg; // a turn: the angle between frames
    return deg === null || deg === undefined ? "–" : `${fixed(deg, 2)}°`;
  }
  const speed = scan?.config?.speed_mm_s;
  if (speed !== null && speed !== undefined) return `${fixed(speed, 2)} mm/s`;
  const step = scan?.config?.step_mm;
  return step === null || step === undefined ? "default step" : `${fixed(step, 2)} mm`;
}

/** A run's exposure for people, "2.00 ms" (``digits`` decimals), or "not recorded" where
 * its recording kept none (an import: the API's exposure_ms 0, "unknown"). */
export function exposureText(scan, digits = 2) {
  const e = scan?.exposure_ms;
  return Number.isFinite(e) && e > 0 ? `${fixed(e, digits)} ms` : "not recorded";
}

/** A fixed run's mode for people: "fixed 2.00 ms", or "fixed, exposure not recorded". */
export function fixedText(scan, digits = 2) {
  const e = exposureText(scan, digits);
  return e.endsWith(" ms") ? `fixed ${e}` : `fixed, exposure ${e}`;
}

/** A run's name for people: "[label · ]part · mode · exposure · step" (a turn:
 * "[label · ]part · turntable · 18.00°"), e.g.
 * "brown_convex · adaptive linear · 2.00 ms · 0.50 mm" (runnames.run_name). */
export function runName(scan) {
  if (!scan) return "";
  let parts = [scan.part ?? "?", modeName(scan), `${fixed(scan.exposure_ms ?? 0, 2)} ms`, stepName(scan)];
  if (scan.config?.motion === "rotary") parts = [scan.part ?? "?", "turntable", stepName(scan)]; // a turn: no exposure
  if (scan.label) parts.unshift(scan.label);
  return parts.join(" · ");
}

/** Short names of runs shown together: the parts of their names (" · " between) that
 * differ among them, e.g. ["Ta · 0.60 ms", "Tb · 2.00 ms"]; their whole names when
 * none differ. */
export function shortNames(names) {
  const split = names.map((n) => n.split(" · "));
  const most = Math.max(0, ...split.map((p) => p.length));
  const differ = [...Array(most).keys()].filter((k) => new Set(split.map((p) => p[k])).size > 1);
  if (!differ.length || names.length < 2) return names;
  return split.map((p) => differ.map((k) => p[k]).filter(Boolean).join(" · "));
}
