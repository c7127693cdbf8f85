// The 3D view's switch: whether this browser embeds viser's client at all. Off, the page
// loads no viser code (no iframe, no /viewer page, no viser websocket); on, the guard
// (viewerguard.js) attaches it and watches that it never holds the page back.
//
// The choice is kept per browser (localStorage). Without one, it is off where WebGL
// renders in software (a PC without a GPU, remote desktop, headless Chromium): there
// viser's client takes the page's main thread for seconds per frame (docs/ui.md).

export const STORAGE_KEY = "stripescan.viewer3d";

/** Renderer strings of WebGL that runs on the CPU. */
const SOFTWARE_RE = /swiftshader|llvmpipe|softpipe|software/i;

/**
 * The WebGL renderer this browser reports (WEBGL_debug_renderer_info's unmasked
 * renderer, else the masked one), and whether it renders in software.
 * @returns {{renderer: string, software: boolean}}
 */
export function webglRenderer() {
  let gl = null;
  try {
    const canvas = document.createElement("canvas");
    gl = canvas.getContext("webgl") ?? canvas.getContext("experimental-webgl");
  } catch {
    gl = null;
  }
  if (!gl) return { renderer: "no WebGL", software: true };
  const info = gl.getExtension("WEBGL_debug_renderer_info");
  const renderer = String(gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER) ?? "");
  gl.getExtension("WEBGL_lose_context")?.loseContext(); // give the context back at once
  return { renderer, software: SOFTWARE_RE.test(renderer) };
}

function stored() {
  try {
    const v = localStorage.getItem(STORAGE_KEY);
    return v === "on" || v === "off" ? v : null;
  } catch {
    return null; // storage blocked: the default each load
  }
}

export class ViewerSwitch {
  /**
   * @param {HTMLInputElement} input the checkbox (#viewer-switch).
   * @param {{onChange: (on: boolean) => void, renderer?: () => {renderer: string, software: boolean}}} opts
   *   onChange: called with the state at start and on every change.
   */
  constructor(input, { onChange, renderer = webglRenderer }) {
    this.input = input;
    this.onChange = onChange;
    const kept = stored();
    // The renderer is asked only where no choice is kept (a WebGL context costs a little).
    this.gl = kept ? null : renderer();
    this.reason = kept ? `your choice in this browser` : this.gl.software
      ? `off by default: WebGL renders in software here (${this.gl.renderer})`
      : `on by default (${this.gl.renderer})`;
    this.on = kept ? kept === "on" : !this.gl.software;
    input.checked = this.on;
    input.dataset.default = kept ? "kept" : this.gl.software ? "software" : "hardware";
    input.closest("label")?.setAttribute("title", `3D view ${this.on ? "on" : "off"}: ${this.reason}`);
    input.addEventListener("change", () => this.set(input.checked));
  }

  /** Turn the 3D view on or off and keep the choice in this browser. */
  set(on) {
    this.on = Boolean(on);
    this.input.checked = this.on;
    try {
      localStorage.setItem(STORAGE_KEY, this.on ? "on" : "off");
    } catch {
      // storage blocked: the choice holds for this page only
    }
    this.reason = "your choice in this browser";
    this.input.closest("label")?.setAttribute("title", `3D view ${this.on ? "on" : "off"}: ${this.reason}`);
    this.onChange(this.on);
  }
}
