// The stripe image's zoom and scale (issue 15, point 9). The stripe is a line one or two
// preview pixels thick across a 640 x 480 black field: "zoom on the stripe" crops the
// rows to a window around it (its centres' rows plus a margin) and stretches them to
// the canvas height, at most MAX_STRETCH times the columns' scale; axes in camera
// pixels (full resolution) say where and how large.

/** The most the rows are stretched beyond the columns' scale. */
export const MAX_STRETCH = 12;
/** Rows kept above and below the stripe's centres, preview px (at least). */
export const MARGIN_ROWS = 12;
const AXIS_LEFT = 44;
const AXIS_BOTTOM = 16;

/**
 * Where the preview goes on the canvas.
 * @param {{width: number, height: number, centers: Array<[number, number]>}} meta the JPEG
 * @param {number} w canvas width, CSS px
 * @param {number} h canvas height, CSS px
 * @param {boolean} zoom crop the rows around the stripe
 * @returns {{src: {x: number, y: number, w: number, h: number},
 *            dst: {x: number, y: number, w: number, h: number}, sx: number, sy: number}}
 *   src in JPEG px, dst in canvas px, sx / sy canvas px per JPEG px
 */
export function previewLayout(meta, w, h, zoom) {
  const aw = Math.max(w - AXIS_LEFT, 10), ah = Math.max(h - AXIS_BOTTOM, 10);
  let y0 = 0, y1 = meta.height;
  const rows = (meta.centers ?? []).map((c) => c[1]).filter(Number.isFinite);
  if (zoom && rows.length) {
    const lo = Math.min(...rows), hi = Math.max(...rows);
    const margin = Math.max(MARGIN_ROWS, 0.25 * (hi - lo));
    y0 = Math.max(0, Math.floor(lo - margin));
    y1 = Math.min(meta.height, Math.ceil(hi + margin + 1));
  }
  const sx = Math.min(aw / meta.width, zoom ? Infinity : ah / meta.height);
  let sy = zoom ? Math.min(ah / (y1 - y0), sx * MAX_STRETCH) : sx;
  if (zoom && sy * (y1 - y0) < ah) {
    // the stretch is capped: show more rows around the stripe to fill the height
    const need = Math.min(meta.height, ah / sy);
    const mid = (y0 + y1) / 2;
    y0 = Math.max(0, Math.min(meta.height - need, mid - need / 2));
    y1 = y0 + need;
    sy = Math.min(ah / (y1 - y0), sx * MAX_STRETCH);
  }
  const dw = meta.width * sx, dh = (y1 - y0) * sy;
  const dst = { x: AXIS_LEFT + (aw - dw) / 2, y: (ah - dh) / 2, w: dw, h: dh };
  return { src: { x: 0, y: y0, w: meta.width, h: y1 - y0 }, dst, sx, sy };
}

/** Tick step for a span: 1, 2 or 5 times a power of ten, about `n` ticks. */
function tickStep(span, n) {
  const raw = span / Math.max(n, 1);
  const p = 10 ** Math.floor(Math.log10(raw));
  return [1, 2, 5, 10].map((k) => k * p).find((s) => s >= raw) ?? 10 * p;
}

/**
 * Axes of the preview in camera pixels: rows on the left, columns below.
 * @param {CanvasRenderingContext2D} ctx
 * @param {ReturnType<typeof previewLayout>} layout
 * @param {number} full camera px per JPEG px (the JPEG is the frame shrunk: 2)
 */
export function drawAxes(ctx, layout, full) {
  const { src, dst, sx, sy } = layout;
  ctx.save();
  ctx.strokeStyle = "#5b6675";
  ctx.fillStyle = "#8b96a5";
  ctx.font = "10px system-ui, sans-serif";
  ctx.lineWidth = 1;
  ctx.textAlign = "right";
  ctx.textBaseline = "middle";
  const rowStep = tickStep(src.h * full, Math.max(2, Math.floor(dst.h / 28)));
  for (let r = Math.ceil((src.y * full) / rowStep) * rowStep; r <= (src.y + src.h) * full; r += rowStep) {
    const y = dst.y + (r / full - src.y) * sy;
    ctx.beginPath(); ctx.moveTo(dst.x - 4, y + 0.5); ctx.lineTo(dst.x, y + 0.5); ctx.stroke();
    ctx.fillText(String(r), dst.x - 6, y);
  }
  ctx.textAlign = "center";
  ctx.textBaseline = "top";
  const colStep = tickStep(src.w * full, Math.max(2, Math.floor(dst.w / 70)));
  for (let c = 0; c <= src.w * full; c += colStep) {
    const x = dst.x + (c / full) * sx;
    ctx.beginPath(); ctx.moveTo(x + 0.5, dst.y + dst.h); ctx.lineTo(x + 0.5, dst.y + dst.h + 4); ctx.stroke();
    ctx.fillText(String(c), x, dst.y + dst.h + 4);
  }
  ctx.save();
  ctx.translate(9, dst.y + dst.h / 2);
  ctx.rotate(-Math.PI / 2);
  ctx.textBaseline = "middle";
  const stretch = sy / sx;
  ctx.fillText(stretch > 1.05 ? `row, px (×${stretch.toFixed(1)})` : "row, px", 0, 0);
  ctx.restore();
  ctx.restore();
}
