// The page's one store of runs (issue 24): every run the page knows, by id, as the
// server last said it. The live view, History, Compare and the selection read it and
// re-render from its changes; none keeps a copy of its own.
//
// Fed by the runs feed (websocket /ws/runs: a snapshot of the newest runs, then every
// change of any run, docs/api.md), by the live view's own websocket for the progress of
// the run it follows, and by the answers of the page's own requests (a run it started).
// GET /api/scans is polled only while the feed is down, and the feed is reconnected
// meanwhile (growing waits); once it is back the poll stops.

import { ACTIVE, api, wsProtocols, wsUrl } from "./api.js";

const LIMIT = 200;
const POLL_MS = 4000;
const RETRY_MAX_MS = 15000;

/** How far along a status is: a run never goes back (queued, running, then ended). */
function rank(status) {
  return status === "queued" ? 0 : status === "running" ? 1 : 2;
}

/** The run to keep of `prev` (what the store holds) and `next` (a newer message, or an
 * older one that crossed it): never back in status; a running run keeps the furthest
 * progress it was seen at (the live view's frames come before the feed's state). */
export function merged(prev, next) {
  if (!prev) return next;
  if (rank(next.status) < rank(prev.status)) return prev;
  if (next.status === "running") {
    const ran = prev.status === "running";
    const furthest = (key) => Math.max(next[key] ?? 0, ran ? prev[key] ?? 0 : 0);
    return { ...next, progress: furthest("progress"), frames: furthest("frames"),
      points: furthest("points") };
  }
  return next;
}

export class RunStore {
  /** @param {{limit?: number, pollMs?: number}} opts */
  constructor({ limit = LIMIT, pollMs = POLL_MS } = {}) {
    this.limit = limit;
    this.pollMs = pollMs;
    this.runs = new Map(); // id -> ScanPublic, as the server last said it
    this.count = 0; // runs in all (the snapshot's count, kept by the changes since)
    this.gone = new Set(); // ids deleted while the page is open: a late message is ignored
    this.listeners = new Set();
    this.ws = null;
    this.connected = false; // the feed's snapshot came and the socket is open
    this.loaded = false; // a snapshot or a poll answered once
    this.retries = 0;
    this.pollTimer = null;
    this.retryTimer = null;
    this.polls = 0; // GET /api/scans made as the fallback (for the tests)
    this.ready = new Promise((resolve) => { this._ready = resolve; });
  }

  /** Open the feed (the poll starts if it cannot). */
  start() {
    this._connect();
  }

  /** Call `fn(change)` on every change: {type: "reset"} after a snapshot or a poll,
   * {type: "run", id, scan, prev, event} and {type: "deleted", id, prev}, and
   * {type: "feed", connected} when the feed goes down or comes back. */
  subscribe(fn) {
    this.listeners.add(fn);
    return () => this.listeners.delete(fn);
  }

  /** The run with this id now (null: not known, or deleted). */
  get(id) {
    return this.runs.get(id) ?? null;
  }

  has(id) {
    return this.runs.has(id);
  }

  /** The runs, newest first (as GET /api/scans lists them). */
  list() {
    return [...this.runs.values()].sort((a, b) =>
      a.created_at < b.created_at ? 1 : a.created_at > b.created_at ? -1 : (a.id < b.id ? 1 : -1));
  }

  /** A run as the server gave it (a message, an answer): kept unless it is older than
   * what the store holds. `event` "queued" or "imported": a new run, counted. */
  put(scan, event = "put") {
    if (!scan?.id || this.gone.has(scan.id)) return;
    const prev = this.runs.get(scan.id) ?? null;
    const next = merged(prev, scan);
    if (next === prev) return;
    if (!prev && (event === "queued" || event === "imported")) this.count += 1;
    this.runs.set(scan.id, next);
    this._emit({ type: "run", id: scan.id, scan: next, prev, event });
  }

  /** Progress of a queued or running run from its own websocket (the live view). */
  progress(id, { progress, frames, points }) {
    const prev = this.runs.get(id);
    if (!prev || !ACTIVE.has(prev.status)) return;
    const next = merged(prev, { ...prev, status: "running", progress, frames, points });
    if (next.progress === prev.progress && next.frames === prev.frames
        && next.points === prev.points && prev.status === "running") return;
    this.runs.set(id, next);
    this._emit({ type: "run", id, scan: next, prev, event: "progress" });
  }

  /** A run was deleted (here or by another client). */
  remove(id) {
    this.gone.add(id);
    const prev = this.runs.get(id) ?? null;
    if (!prev) return;
    this.runs.delete(id);
    this.count = Math.max(this.count - 1, 0);
    this._emit({ type: "deleted", id, prev });
  }

  /** Load the list with GET /api/scans now (a refresh asked for, or the feed down). */
  async refresh() {
    this.polls += 1;
    const { data, count } = await api.get(`/api/scans?limit=${this.limit}`);
    this._reset(data, count);
  }

  _reset(data, count) {
    const before = this.runs;
    this.runs = new Map();
    for (const scan of data) {
      if (this.gone.has(scan.id)) continue;
      this.runs.set(scan.id, merged(before.get(scan.id), scan));
    }
    this.count = count;
    this.loaded = true;
    this._ready();
    this._emit({ type: "reset" });
  }

  _emit(change) {
    for (const fn of [...this.listeners]) {
      try {
        fn(change);
      } catch (err) {
        console.error("a run store subscriber failed", err);
      }
    }
  }

  // ------------------------------------------------------------------ the feed

  _connect() {
    clearTimeout(this.retryTimer);
    this.retryTimer = null;
    let ws;
    try {
      ws = new WebSocket(wsUrl(`/ws/runs?limit=${this.limit}`), wsProtocols());
    } catch {
      this._down();
      return;
    }
    this.ws = ws;
    ws.addEventListener("message", (ev) => {
      if (this.ws !== ws || typeof ev.data !== "string") return;
      this._onMessage(JSON.parse(ev.data));
    });
    ws.addEventListener("close", () => {
      if (this.ws !== ws) return;
      this.ws = null;
      this._down();
    });
  }

  _onMessage(msg) {
    switch (msg.type) {
      case "runs":
        this.retries = 0;
        this._stopPolling();
        this._reset(msg.data, msg.count);
        if (!this.connected) {
          this.connected = true;
          this._emit({ type: "feed", connected: true });
        }
        break;
      case "run":
        this.put(msg.scan, msg.event);
        break;
      case "run_deleted":
        this.remove(msg.id);
        break;
      default:
        break;
    }
  }

  /** The feed closed (or never opened): poll meanwhile, and try it again later. */
  _down() {
    const was = this.connected;
    this.connected = false;
    if (was) this._emit({ type: "feed", connected: false });
    this._startPolling();
    const wait = Math.min(1000 * 2 ** this.retries, RETRY_MAX_MS);
    this.retries += 1;
    this.retryTimer = setTimeout(() => this._connect(), wait);
  }

  _startPolling() {
    if (this.pollTimer) return;
    const poll = () => {
      if (this.connected) return;
      this.refresh().catch(() => {}); // unreachable: the page's health line says so
    };
    this.pollTimer = setInterval(poll, this.pollMs);
    poll();
  }

  _stopPolling() {
    clearInterval(this.pollTimer);
    this.pollTimer = null;
  }
}
