// A section tool's profile (POST /api/scans/{id}/measure's `profile`, the tool's frame:
// s along the section, z up) with what the tool found on it (`marks`, docs/measure.md):
// polylines, a single point as a marker. Under the mouse: s and the profile's z there.
// The canvas keeps data-tool, data-points, data-marks (labels), data-span (first, last
// s) and data-at (the section's y or x) for the tests.

import { fmt } from "./api.js";

const COLOURS = {
  level: "#ffb300", edge: "#ef5350", shoulder: "#66bb6a", wall: "#ab47bc",
  corner: "#ef5350", depth: "#ffee58", flush: "#ffee58", line: "#ff7043",
};
const PAD = { left: 44, right: 10, top: 18, bottom: 20 }; // px

export class ProfilePlot {
  /** @param {HTMLCanvasElement} canvas @param {HTMLElement} readout */
  constructor(canvas, readout) {
    this.canvas = canvas;
    this.readout = readout;
    this.tool = null;
    canvas.addEventListener("mousemove", (ev) => this.hover(ev));
    canvas.addEventListener("mouseleave", () => { this.readout.textContent = ""; });
  }

  /** Draw one tool's result (its profile, marks and values); null clears the plot. */
  show(tool) {
    this.tool = tool && tool.profile && tool.profile.s_mm.length > 1 ? tool : null;
    const ctx = this.canvas.getContext("2d");
    const { width: W, height: H } = this.canvas;
    ctx.clearRect(0, 0, W, H);
    const ds = this.canvas.dataset;
    ds.tool = this.tool ? tool.name : "";
    ds.points = this.tool ? String(tool.profile.s_mm.length) : "0";
    ds.marks = this.tool ? tool.marks.map((m) => m.label).join(",") : "";
    if (!this.tool) {
      Object.assign(ds, { span: "", at: "" });
      return;
    }
    const { s_mm: s, z_mm: z } = tool.profile;
    Object.assign(ds, { span: `${s[0]},${s[s.length - 1]}`, at: String(tool.profile.at_mm) });
    const zs = [...z, ...tool.marks.flatMap((m) => m.z_mm)];
    const zLo = Math.min(...zs);
    const zHi = Math.max(...zs);
    const zPad = (zHi - zLo) * 0.08 || 0.1;
    this.box = { s0: s[0], s1: s[s.length - 1], z0: zLo - zPad, z1: zHi + zPad };
    const [X, Y] = [(v) => this.x(v), (v) => this.y(v)];
    this.axes(ctx);
    ctx.strokeStyle = "#4fc3f7";
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    s.forEach((v, i) => ctx.lineTo(X(v), Y(z[i])));
    ctx.stroke();
    for (const m of tool.marks) {
      ctx.strokeStyle = COLOURS[m.label] || "#fff";
      ctx.fillStyle = ctx.strokeStyle;
      ctx.lineWidth = 2;
      if (m.s_mm.length === 1) {
        ctx.beginPath();
        ctx.arc(X(m.s_mm[0]), Y(m.z_mm[0]), 4, 0, 2 * Math.PI);
        ctx.fill();
        continue;
      }
      ctx.setLineDash(m.label === "depth" || m.label === "flush" ? [3, 3] : []);
      ctx.beginPath();
      m.s_mm.forEach((v, i) => ctx.lineTo(X(v), Y(m.z_mm[i])));
      ctx.stroke();
      ctx.setLineDash([]);
    }
    ctx.fillStyle = "#ccc";
    ctx.font = "11px sans-serif";
    const values = Object.entries(tool.values).map(([k, v]) => `${k} ${fmt(v, 4)}`).join("  ");
    ctx.fillText(`${tool.name} (${tool.type}): ${values}`, PAD.left, 12);
  }

  x(s) {
    const { s0, s1 } = this.box;
    return PAD.left + (s - s0) / Math.max(s1 - s0, 1e-9) * (this.canvas.width - PAD.left - PAD.right);
  }

  y(z) {
    const { z0, z1 } = this.box;
    return this.canvas.height - PAD.bottom - (z - z0) / (z1 - z0) * (this.canvas.height - PAD.top - PAD.bottom);
  }

  axes(ctx) {
    const { s0, s1, z0, z1 } = this.box;
    const { width: W, height: H } = this.canvas;
    ctx.strokeStyle = "#555";
    ctx.lineWidth = 1;
    ctx.strokeRect(PAD.left, PAD.top, W - PAD.left - PAD.right, H - PAD.top - PAD.bottom);
    ctx.fillStyle = "#aaa";
    ctx.font = "10px sans-serif";
    const along = this.tool.profile.along ? "y" : "x";
    ctx.fillText(`${fmt(z1, 3)}`, 2, PAD.top + 8);
    ctx.fillText(`${fmt(z0, 3)}`, 2, H - PAD.bottom);
    ctx.fillText(`${along} ${fmt(s0, 2)}`, PAD.left, H - 6);
    const right = `${fmt(s1, 2)} mm`;
    ctx.fillText(right, W - PAD.right - ctx.measureText(right).width, H - 6);
  }

  hover(ev) {
    if (!this.tool) return;
    const box = this.canvas.getBoundingClientRect();
    const px = (ev.clientX - box.left) * this.canvas.width / box.width;
    const { s0, s1 } = this.box;
    const sv = s0 + (px - PAD.left) / (this.canvas.width - PAD.left - PAD.right) * (s1 - s0);
    const { s_mm: s, z_mm: z } = this.tool.profile;
    let i = 0;
    while (i < s.length - 1 && Math.abs(s[i + 1] - sv) < Math.abs(s[i] - sv)) i += 1;
    const along = this.tool.profile.along ? "y" : "x";
    this.readout.textContent = `${along} ${fmt(s[i], 2)}  z ${fmt(z[i], 3)} mm`;
  }
}
