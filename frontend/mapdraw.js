// The height map of one run on a canvas (gray by height, rows along y downwards) with
// the job's tools on it: a region is a rectangle, a section a line (across the laser
// line at one y, or along the scan at one x). Dragging on empty map draws a new one;
// dragging a tool moves it, dragging a region's edge or corner or a section's end
// resizes it. Under the mouse: the part-frame x, y and the map's z there.

import { fmt } from "./api.js";

const MAP_WIDTH = 640; // the height map's largest size on the page, px
const MAP_HEIGHT = 400;
const HANDLE_PX = 6; // how near an edge, a corner or a section's end grabs it
const MIN_SPAN_MM = 0.5; // a drawn region's side or section's length at least

const r1 = (v) => Math.round(v * 10) / 10;
const sorted = (a, b) => [Math.min(a, b), Math.max(a, b)];

/** A section's parts: its span's axis ("x" across, "y" along), the span, its position. */
function sectionAxes(section) {
  return Array.isArray(section.x_mm)
    ? { span: "x", at: "y", lo: section.x_mm[0], hi: section.x_mm[1], pos: section.y_mm }
    : { span: "y", at: "x", lo: section.y_mm[0], hi: section.y_mm[1], pos: section.x_mm };
}

/** A tool's shape moved by (dx, dy) mm, or one of its ends moved (`grab`: "move", or
 * the interval ends it holds: {x: 0 | 1 | null, y: 0 | 1 | null}). */
export function edited(shape, grab, dx, dy) {
  const d = { x: dx, y: dy };
  if (shape.region) {
    const out = {};
    for (const ax of ["x", "y"]) {
      const iv = [...shape.region[`${ax}_mm`]];
      if (grab === "move") iv.forEach((_, i) => { iv[i] += d[ax]; });
      else if (grab[ax] !== null) iv[grab[ax]] += d[ax];
      out[`${ax}_mm`] = sorted(r1(iv[0]), r1(iv[1]));
    }
    return { region: out };
  }
  const s = sectionAxes(shape.section);
  const iv = [s.lo, s.hi];
  let pos = s.pos;
  if (grab === "move") {
    iv[0] += d[s.span];
    iv[1] += d[s.span];
    pos += d[s.at];
  } else {
    iv[grab[s.span]] += d[s.span];
  }
  return { section: { [`${s.at}_mm`]: r1(pos), [`${s.span}_mm`]: sorted(r1(iv[0]), r1(iv[1])) } };
}

export class MapDraw {
  /** @param {HTMLCanvasElement} canvas
   * @param {{kind: () => "region" | "section", onDraw: (shape: object) => void,
   *   onEdit: (name: string, shape: object) => void, onPick: (name: string) => void,
   *   readout: HTMLElement}} opts */
  constructor(canvas, { kind, onDraw, onEdit, onPick, readout }) {
    Object.assign(this, { canvas, kind, onDraw, onEdit, onPick, readout });
    this.scanId = null;
    this.shapes = []; // [{name, region} | {name, section}], mm
    this.picked = null;
    this.drag = null;
    canvas.addEventListener("pointerdown", (ev) => this.down(ev));
    canvas.addEventListener("pointermove", (ev) => this.move(ev));
    canvas.addEventListener("pointerup", (ev) => this.up(ev));
    canvas.addEventListener("pointerleave", () => { if (!this.drag) this.showCursor(null); });
  }

  show(scanId, m, shapes) {
    this.scanId = scanId;
    this.m = m;
    this.shapes = shapes;
    const scale = Math.min(MAP_WIDTH / m.nx, MAP_HEIGHT / m.ny);
    this.scale = scale;
    this.per = scale / m.cell_mm; // canvas px per mm
    this.canvas.width = Math.max(1, Math.round(m.nx * scale));
    this.canvas.height = Math.max(1, Math.round(m.ny * scale));
    const img = new ImageData(m.nx, m.ny);
    const [lo, hi] = m.z_range_mm;
    for (let i = 0; i < m.ny; i++) {
      for (let j = 0; j < m.nx; j++) {
        const z = m.z_mm[i][j];
        const g = z === null ? 0 : Math.round(40 + 215 * (z - lo) / Math.max(hi - lo, 1e-9));
        const k = 4 * (i * m.nx + j);
        img.data[k] = g; img.data[k + 1] = g; img.data[k + 2] = g; img.data[k + 3] = 255;
      }
    }
    this.bitmap = document.createElement("canvas");
    this.bitmap.width = m.nx;
    this.bitmap.height = m.ny;
    this.bitmap.getContext("2d").putImageData(img, 0, 0);
    Object.assign(this.canvas.dataset, { x0: m.x0_mm, y0: m.y0_mm, mmPx: this.per, scan: scanId });
    this.draw();
  }

  setShapes(shapes) {
    this.shapes = shapes;
    this.draw();
  }

  /** The canvas px of a mouse event. */
  px(ev) {
    const box = this.canvas.getBoundingClientRect();
    return [(ev.clientX - box.left) * this.canvas.width / box.width,
      (ev.clientY - box.top) * this.canvas.height / box.height];
  }

  /** The part-frame (x, y) in mm of canvas px. */
  mm([px, py]) {
    return [this.m.x0_mm + px / this.per, this.m.y0_mm + py / this.per];
  }

  /** Canvas px of part-frame mm. */
  at(x, y) {
    return [(x - this.m.x0_mm) * this.per, (y - this.m.y0_mm) * this.per];
  }

  /** The map's z (mm) at (x, y), null off the map or in a hole. */
  zAt(x, y) {
    const j = Math.floor((x - this.m.x0_mm) / this.m.cell_mm);
    const i = Math.floor((y - this.m.y0_mm) / this.m.cell_mm);
    if (i < 0 || j < 0 || i >= this.m.ny || j >= this.m.nx) return null;
    return this.m.z_mm[i][j];
  }

  showCursor(p) {
    if (!this.readout) return;
    if (!p) {
      this.readout.textContent = "";
      Object.assign(this.readout.dataset, { x: "", y: "", z: "" });
      return;
    }
    const [x, y] = this.mm(p);
    const z = this.zAt(x, y);
    this.readout.textContent = `x ${fmt(x, 2)}  y ${fmt(y, 2)}  z ${z === null ? "–" : fmt(z, 3)} mm`;
    Object.assign(this.readout.dataset, { x: x.toFixed(3), y: y.toFixed(3), z: z === null ? "" : z.toFixed(4) });
  }

  /** The tool under canvas px p and what of it is grabbed: {name, grab} or null. */
  hit([px, py]) {
    const near = (a, b) => Math.abs(a - b) <= HANDLE_PX;
    for (const shape of [...this.shapes].reverse()) {
      if (shape.region) {
        const [x0, y0] = this.at(shape.region.x_mm[0], shape.region.y_mm[0]);
        const [x1, y1] = this.at(shape.region.x_mm[1], shape.region.y_mm[1]);
        const inX = px > x0 - HANDLE_PX && px < x1 + HANDLE_PX;
        const inY = py > y0 - HANDLE_PX && py < y1 + HANDLE_PX;
        if (!inX || !inY) continue;
        const gx = near(px, x0) ? 0 : near(px, x1) ? 1 : null;
        const gy = near(py, y0) ? 0 : near(py, y1) ? 1 : null;
        return { name: shape.name, grab: gx === null && gy === null ? "move" : { x: gx, y: gy } };
      }
      const s = sectionAxes(shape.section);
      const p = { x: px, y: py };
      const [a, b] = s.span === "x" ? [this.at(s.lo, s.pos), this.at(s.hi, s.pos)]
        : [this.at(s.pos, s.lo), this.at(s.pos, s.hi)];
      const k = s.span === "x" ? 0 : 1; // the canvas axis the section runs along
      const along = s.span === "x" ? p.x : p.y;
      const across = s.span === "x" ? p.y : p.x;
      if (!near(across, a[1 - k]) || along < a[k] - HANDLE_PX || along > b[k] + HANDLE_PX) continue;
      const end = near(along, a[k]) ? 0 : near(along, b[k]) ? 1 : null;
      const grab = end === null ? "move" : { x: null, y: null, [s.span]: end };
      return { name: shape.name, grab };
    }
    return null;
  }

  down(ev) {
    if (!this.scanId) return;
    const p = this.px(ev);
    const hit = this.hit(p);
    this.drag = { a: this.mm(p), b: this.mm(p), hit, moved: false };
    this.canvas.setPointerCapture(ev.pointerId);
  }

  move(ev) {
    if (!this.m) return;
    const p = this.px(ev);
    this.showCursor(p);
    if (!this.drag) {
      const hit = this.hit(p);
      this.canvas.style.cursor = !hit ? "crosshair" : hit.grab === "move" ? "move" : "nwse-resize";
      return;
    }
    this.drag.b = this.mm(p);
    this.drag.moved = true;
    this.draw();
  }

  /** The tool being dragged, as it stands now. */
  dragged() {
    const { hit, a, b } = this.drag;
    const shape = this.shapes.find((s) => s.name === hit.name);
    return { name: hit.name, ...edited(shape, hit.grab, b[0] - a[0], b[1] - a[1]) };
  }

  /** The new tool being drawn: a region, or a section across (mostly along x) or along. */
  drawing() {
    const { a, b } = this.drag;
    if (this.kind() === "region") {
      return { region: { x_mm: sorted(r1(a[0]), r1(b[0])), y_mm: sorted(r1(a[1]), r1(b[1])) } };
    }
    return Math.abs(b[0] - a[0]) >= Math.abs(b[1] - a[1])
      ? { section: { y_mm: r1(a[1]), x_mm: sorted(r1(a[0]), r1(b[0])) } }
      : { section: { x_mm: r1(a[0]), y_mm: sorted(r1(a[1]), r1(b[1])) } };
  }

  up(ev) {
    if (!this.drag) return;
    this.drag.b = this.mm(this.px(ev));
    const { hit, moved } = this.drag;
    if (hit) {
      const shape = moved ? this.dragged() : null;
      this.drag = null;
      this.picked = hit.name;
      if (shape) {
        this.shapes = this.shapes.map((s) => (s.name === hit.name ? shape : s));
        this.draw();
        this.onEdit(hit.name, shape);
      } else {
        this.draw();
        this.onPick(hit.name);
      }
      return;
    }
    const shape = this.drawing();
    this.drag = null;
    this.draw();
    const spans = shape.region ? [shape.region.x_mm, shape.region.y_mm]
      : [sectionAxes(shape.section)].map((s) => [s.lo, s.hi]);
    if (spans.every(([lo, hi]) => hi - lo >= MIN_SPAN_MM)) this.onDraw(shape);
  }

  draw() {
    const ctx = this.canvas.getContext("2d");
    ctx.clearRect(0, 0, this.canvas.width, this.canvas.height);
    if (!this.m) return;
    ctx.imageSmoothingEnabled = false;
    ctx.drawImage(this.bitmap, 0, 0, this.m.nx * this.scale, this.m.ny * this.scale);
    let shapes = this.shapes;
    if (this.drag && this.drag.hit && this.drag.moved) {
      const now = this.dragged();
      shapes = shapes.map((s) => (s.name === now.name ? now : s));
    }
    for (const shape of shapes) {
      this.stroke(ctx, shape, shape.name === this.picked ? "#ffee58" : "#4fc3f7");
    }
    if (this.drag && !this.drag.hit) this.stroke(ctx, this.drawing(), "#ffb300");
  }

  stroke(ctx, shape, colour) {
    ctx.strokeStyle = colour;
    ctx.fillStyle = colour;
    ctx.lineWidth = 2;
    if (shape.region) {
      const [x0, y0] = this.at(shape.region.x_mm[0], shape.region.y_mm[0]);
      const [x1, y1] = this.at(shape.region.x_mm[1], shape.region.y_mm[1]);
      ctx.strokeRect(x0, y0, x1 - x0, y1 - y0);
    } else {
      const s = sectionAxes(shape.section);
      const [a, b] = s.span === "x" ? [this.at(s.lo, s.pos), this.at(s.hi, s.pos)]
        : [this.at(s.pos, s.lo), this.at(s.pos, s.hi)];
      ctx.beginPath();
      ctx.moveTo(...a);
      ctx.lineTo(...b);
      ctx.stroke();
      for (const e of [a, b]) ctx.fillRect(e[0] - 3, e[1] - 3, 6, 6);
    }
    if (shape.name) {
      const [x, y] = shape.region ? this.at(shape.region.x_mm[0], shape.region.y_mm[0])
        : this.at(...(Array.isArray(shape.section.x_mm) ? [shape.section.x_mm[0], shape.section.y_mm]
          : [shape.section.x_mm, shape.section.y_mm[0]]));
      ctx.font = "11px sans-serif";
      ctx.fillText(shape.name, x + 2, y - 4);
    }
  }
}
