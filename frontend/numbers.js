// Numbers as operators type them (issue 15): a decimal point or a decimal comma
// ("0,5" is 0.5), nothing else. A browser's type=number input dropped the comma of
// "0,5" and sent 5; the forms' numeric fields are text inputs (inputmode="decimal")
// read by parseNumber, which refuses what it cannot read exactly.

const DECIMAL = /^[+-]?(?:\d+(?:[.,]\d*)?|[.,]\d+)(?:[eE][+-]?\d+)?$/;

/**
 * The number a field's text means, or an error message.
 *
 * Accepts "2.5", "2,5", ",5", "1e-3", surrounding spaces; refuses thousands
 * separators ("1,234.5", "1.234,5", "1 000"), several separators and anything else.
 * @param {string} text
 * @param {{integer?: boolean}} [opts] integer: refuse a fraction
 * @returns {{value: number} | {error: string}}
 */
export function parseNumber(text, { integer = false } = {}) {
  const t = String(text).trim();
  if (!DECIMAL.test(t)) {
    const both = t.includes(",") && t.includes(".");
    return { error: both
      ? `“${t}” has both a comma and a point: write one decimal separator, no thousands separator`
      : `“${t}” is not a number` };
  }
  const value = Number(t.replace(",", "."));
  if (!Number.isFinite(value)) return { error: `“${t}” is not a number` };
  if (integer && !Number.isInteger(value)) return { error: `“${t}” is not a whole number` };
  return { value };
}

/** A number as the run bar and messages show it: at most 6 significant digits, a point. */
export function showNumber(v) {
  if (v === null || v === undefined || !Number.isFinite(Number(v))) return "–";
  return String(Number(Number(v).toPrecision(6)));
}

/** What the run bar echoes of a run's stored configuration (the values the server got):
 * exposure, step or speed, band. */
export function setupEcho(scan) {
  const c = scan?.config;
  if (!c) return "";
  const parts = [];
  if (c.exposure_ms !== undefined) {
    const what = c.mode === "adaptive" ? "start" : c.mode === "multi_exposure" ? "centre" : "exposure";
    parts.push(`${what} ${showNumber(c.exposure_ms)} ms`);
  }
  if (c.speed_mm_s !== null && c.speed_mm_s !== undefined) parts.push(`${showNumber(c.speed_mm_s)} mm/s`);
  else if (c.step_mm !== null && c.step_mm !== undefined) parts.push(`step ${showNumber(c.step_mm)} mm`);
  else parts.push("step: the part's");
  if (Array.isArray(c.band_px) && c.band_px.length === 2) {
    parts.push(`band ${showNumber(c.band_px[0])}–${showNumber(c.band_px[1])} px`);
  }
  return parts.join(" · ");
}
