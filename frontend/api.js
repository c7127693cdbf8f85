// The workstation's HTTP API (docs/api.md) and the message banner.

/** An error the API answered (or a failure to reach it), with the API's `detail`. */
export class ApiError extends Error {
  constructor(status, detail) {
    super(detail);
    this.status = status;
    this.detail = detail;
  }
}

/** The API's `detail` as one line: a string, or FastAPI's list of field errors. */
export function detailText(detail) {
  if (typeof detail === "string") return detail;
  if (Array.isArray(detail)) {
    return detail
      .map((d) => {
        const loc = Array.isArray(d.loc) ? d.loc.filter((p) => p !== "body").join(".") : "";
        return loc ? `${loc}: ${d.msg}` : String(d.msg ?? JSON.stringify(d));
      })
      .join("; ");
  }
  return detail === undefined ? "" : JSON.stringify(detail);
}

// The workstation's token, when it asks for one (a workstation reachable from other
// machines does): taken from ?token= in the page address or entered by the operator.
const TOKEN_KEY = "stripescan.token";

export function getToken() {
  return sessionStorage.getItem(TOKEN_KEY) || "";
}

export function setToken(token) {
  if (token) sessionStorage.setItem(TOKEN_KEY, token);
  else sessionStorage.removeItem(TOKEN_KEY);
}

/** The websocket address of a path on this workstation (no token: see wsProtocols). */
export function wsUrl(path) {
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  return `${proto}//${location.host}${path}`;
}

/** The subprotocols a websocket offers: "stripescan", and the token (if any) as
 * "stripescan-token.<base64url>", so that it never appears in an address or a log. */
export function wsProtocols() {
  const token = getToken();
  if (!token) return ["stripescan"];
  const bytes = new TextEncoder().encode(token);
  const b64 = btoa(String.fromCharCode(...bytes)).replace(/\+/g, "-").replace(/\//g, "_").replace(/=+$/, "");
  return ["stripescan", `stripescan-token.${b64}`];
}

/** The 3D view's websocket address for viser's client, which offers no subprotocol of
 * ours: the token rides in its query (the workstation keeps it out of its log). */
export function viewerWsUrl() {
  const token = getToken();
  return wsUrl("/viewer") + (token ? `?token=${encodeURIComponent(token)}` : "");
}

/** Called with the error when the API answers 401 (set by the app). */
export const hooks = { onUnauthorized: null };

async function request(method, path, body) {
  const init = { method, headers: {} };
  const token = getToken();
  if (token) init.headers["X-Stripescan-Token"] = token;
  if (body instanceof FormData) {
    init.body = body; // multipart: the browser sets the Content-Type with its boundary
  } else if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  let resp;
  try {
    resp = await fetch(path, init);
  } catch (err) {
    throw new ApiError(0, `the workstation is not reachable (${method} ${path}: ${err.message})`);
  }
  if (resp.status === 204) return null;
  const text = await resp.text();
  let data = null;
  if (text) {
    try {
      data = JSON.parse(text);
    } catch {
      data = null;
    }
  }
  if (!resp.ok) {
    const detail = data && data.detail !== undefined ? detailText(data.detail) : text.slice(0, 200);
    const err = new ApiError(resp.status, detail || `${method} ${path} failed with HTTP ${resp.status}`);
    if (resp.status === 401 && hooks.onUnauthorized) hooks.onUnauthorized(err);
    throw err;
  }
  return data;
}

export const api = {
  get: (path) => request("GET", path),
  post: (path, body) => request("POST", path, body ?? {}),
  put: (path, body) => request("PUT", path, body ?? {}),
  del: (path) => request("DELETE", path),
  upload: (path, form) => request("POST", path, form),
};

let cfg = null;

/** Load the workstation's defaults, limits and choices (GET /api/config) once: the UI
 * keeps no copies of them. */
export async function loadConfig() {
  cfg = await api.get("/api/config");
  return cfg;
}

/** The configuration loadConfig() loaded (ConfigPublic), or null before it. */
export function config() {
  return cfg;
}

/** Where a run's file downloads from. */
export function fileUrl(scanId, name) {
  return `/api/scans/${encodeURIComponent(scanId)}/files/${encodeURIComponent(name)}`;
}

export const FILE_NAMES = ["cloud.ply", "mesh.ply", "report.json", "frames.csv"];
export const ACTIVE = new Set(["queued", "running"]);

// ---------------------------------------------------------------------------- banner

const banner = () => document.getElementById("banner");
let infoTimer = null;

/** Show a message in the banner. Errors stay until dismissed; info fades after a while. */
export function showMessage(text, kind = "error") {
  const el = banner();
  el.querySelector(".banner-text").textContent = text;
  el.dataset.kind = kind;
  el.hidden = false;
  clearTimeout(infoTimer);
  if (kind !== "error") infoTimer = setTimeout(hideMessage, 6000);
}

export function hideMessage() {
  banner().hidden = true;
}

/** Show an error: an ApiError's detail, prefixed by what was being done. */
export function showError(what, err) {
  const msg = err instanceof ApiError ? err.detail : String(err?.message ?? err);
  const code = err instanceof ApiError && err.status ? ` (HTTP ${err.status})` : "";
  showMessage(`${what}: ${msg}${code}`, "error");
}

/** A number as text with a fixed number of decimals, or an en dash when missing. */
export function fmt(value, digits = 2) {
  return value === null || value === undefined || !Number.isFinite(Number(value))
    ? "–"
    : Number(value).toFixed(digits);
}

/** A count with thousands separators, or an en dash. */
export function fmtInt(value) {
  return value === null || value === undefined || !Number.isFinite(Number(value))
    ? "–"
    : Math.round(Number(value)).toLocaleString("en-US");
}

/** Seconds as "1 h 02 min", "3 min 05 s" or "12 s". */
export function fmtDuration(seconds) {
  if (!Number.isFinite(seconds) || seconds < 0) return "–";
  const s = Math.round(seconds);
  if (s >= 3600) return `${Math.floor(s / 3600)} h ${String(Math.floor((s % 3600) / 60)).padStart(2, "0")} min`;
  if (s >= 60) return `${Math.floor(s / 60)} min ${String(s % 60).padStart(2, "0")} s`;
  return `${s} s`;
}

/** Create an element with attributes and children. */
export function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === null || v === undefined || v === false) continue;
    if (k === "class") node.className = v;
    else if (k === "style") node.style.cssText = v; // CSSOM: allowed by the page's CSP
    else if (k === "dataset") Object.assign(node.dataset, v);
    else if (k.startsWith("on")) node.addEventListener(k.slice(2), v);
    else if (v === true) node.setAttribute(k, "");
    else node.setAttribute(k, String(v));
  }
  for (const c of children.flat()) {
    if (c === null || c === undefined || c === false) continue;
    node.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return node;
}
