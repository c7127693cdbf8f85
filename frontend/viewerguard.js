// The 3D view's watchdog: the page's own work (the stripe image, charts, live profile,
// height map, the controls) must never wait on the 3D view. viser's client runs in a
// same-origin iframe, so Chromium runs it on the page's main thread; where WebGL renders
// in software it can take that thread for seconds at a time. (Another origin with
// Origin-Agent-Cluster gives it a process of its own, but the page's frames still wait
// on the one GPU process that renders both: measured, docs/architecture.md.)
//
// The guard owns the iframe: it exists only while the 3D view is switched on
// (viewerswitch.js). It watches always, live run or not, two signs that the page waits:
// the lag of its own timer (how late a 250 ms tick fires) and the long tasks Chromium
// reports (PerformanceObserver "longtask"). One stall of stallMs or more, or two late
// ticks within a few, detach the view (src about:blank) and say so over it, with a
// Resume button; while the client loads (viser's bundle, the first scene) it allows one
// stall of up to loadStallMs. A view paused during a live run is attached again by itself
// when that run ends, and any paused view when a new run has its first frame (its cloud
// grows from nothing); else it stays paused until Resume.
//
// Measured in headless chromium during a 1000-frame scan (see docs/ui.md): the lag of a
// 100 ms timer was ~2.9 s with the view shown, still 0.3-1.2 s with it display:none
// (viser's client keeps decoding its messages), and ~0 s once its src was detached.

const PERIOD_MS = 250;

/** The iframe's src while the guard has detached it. */
export const DETACHED = "about:blank";

export class ViewerGuard {
  /**
   * @param {HTMLElement} box the 3D view's box: the iframe is made in it when switched on.
   * @param {{frameIndex?: () => ({scanId: string|null, index: number|null}), watch?: () => boolean,
   *          drawn?: () => boolean,
   *          lagMs?: number, strikes?: number, windowTicks?: number, graceMs?: number,
   *          stallMs?: number, loadStallMs?: number}} opts
   *   frameIndex: the run shown and the index of its last frame (for "N frames behind");
   *   watch: whether the page has live work now (a run in progress): a view paused then is
   *     attached again by itself when it ends;
   *   drawn: whether the live view has drawn the shown run's first stripe image (a new
   *     run's view is attached again only after it: the image comes first);
   *   lagMs: a timer this late counts as a strike; strikes: that many within windowTicks ticks pause;
   *   stallMs: one stall (long task or late tick) this long pauses at once;
   *   loadStallMs: the same while the client loads, and graceMs after it drew its canvas.
   */
  constructor(box, { frameIndex = () => ({ scanId: null, index: null }), watch = () => true,
    drawn = () => true, lagMs = 400,
    strikes = 2, windowTicks = 8, graceMs = 3000, stallMs = 1000, loadStallMs = 4000 } = {}) {
    this.box = box;
    this.frame = null; // the iframe, while switched on
    this.frameIndex = frameIndex;
    this.watch = watch;
    this.drawn = drawn;
    this.lagMs = lagMs;
    this.maxStrikes = strikes;
    this.graceMs = graceMs;
    this.stallMs = stallMs;
    this.loadStallMs = loadStallMs;
    this.windowTicks = windowTicks;
    this.enabled = false;
    this.src = null; // the 3D view's address (set by setSrc)
    this.paused = false;
    this.strikes = 0;
    this.lastLagMs = 0;
    this.behind = 0;
    this.stalls = []; // {ms, kind: "longtask"|"timer", at} that paused the view (for tests and the note)
    this.resumes = []; // {why, at}: when it was attached again
    this._resumeAfterRun = false;
    this._mark = null; // {scanId, index} of the last frame counted while paused
    this._graceUntil = 0;
    this._last = performance.now();
    this._buildNote();
    document.addEventListener("visibilitychange", () => { this._last = performance.now(); });
    this._observeLongTasks();
    this.timer = setInterval(() => this._tick(), PERIOD_MS);
  }

  _buildNote() {
    this.note = document.createElement("div");
    this.note.className = "viewer-paused";
    this.note.id = "viewer-paused";
    this.note.hidden = true;
    this.text = document.createElement("span");
    this.text.id = "viewer-paused-text";
    const resume = document.createElement("button");
    resume.type = "button";
    resume.className = "btn small";
    resume.id = "viewer-resume";
    resume.textContent = "Resume";
    resume.title = "attach the 3D view again (it pauses again if the page falls behind)";
    resume.addEventListener("click", () => this.resume("button"));
    this.note.append(this.text, resume);
    this.box.append(this.note);
  }

  _observeLongTasks() {
    if (typeof PerformanceObserver === "undefined"
        || !(PerformanceObserver.supportedEntryTypes ?? []).includes("longtask")) return;
    new PerformanceObserver((list) => {
      for (const entry of list.getEntries()) this._stall(entry.duration, "longtask");
    }).observe({ type: "longtask" });
  }

  /** Switch the 3D view on (make its iframe and attach it) or off (remove the iframe:
   * its websocket closes and no viser code stays in the page). */
  enable(on) {
    this.enabled = Boolean(on);
    this.paused = false;
    this.note.hidden = true;
    if (!this.enabled) {
      this.frame?.remove();
      this.frame = null;
      return;
    }
    if (!this.frame) {
      this.frame = document.createElement("iframe");
      this.frame.id = "viewer-frame";
      this.frame.title = "3D view of the point cloud and surface";
      this.box.prepend(this.frame);
    }
    this._attach();
  }

  /** The 3D view's address: attached at once where switched on and not paused. */
  setSrc(src) {
    this.src = src;
    if (this.enabled && !this.paused) this._attach();
  }

  /** Whether the 3D view is attached (switched on, has its src, not paused). */
  get attached() {
    return this.enabled && Boolean(this.src) && !this.paused;
  }

  /** Whether the attached client is past its loading and grace (or the view is paused). */
  get settled() {
    return this.paused || (this.attached && !this._loading && performance.now() >= this._graceUntil);
  }

  /** Detach the 3D view and say why over it. */
  pause(lagMs = this.lastLagMs) {
    if (this.paused || !this.enabled) return;
    this.paused = true;
    this._resumeAfterRun = this.watch();
    this._pausedOn = this.frameIndex().scanId;
    this.strikes = 0;
    this.behind = 0;
    this._mark = this.frameIndex();
    if (this.frame) this.frame.src = DETACHED;
    this.note.dataset.lagMs = String(Math.round(lagMs));
    this.note.hidden = false;
    this._renderNote();
  }

  /** Attach the 3D view again (viser resends its scene on connect). */
  resume(why = "resume") {
    if (!this.paused) return;
    this.paused = false;
    this.resumes.push({ why, at: Math.round(performance.now()) });
    this.note.hidden = true;
    this._attach();
  }

  _attach() {
    if (!this.src || !this.frame) return;
    this.strikes = 0;
    this._strikeTimes = [];
    // Armed graceMs after the client has drawn its canvas (loading viser's bundle and its
    // first scene are long tasks of their own): till then only loadStallMs pauses.
    this._graceUntil = Infinity;
    this._loading = true;
    if (this.frame.getAttribute("src") !== this.src) this.frame.src = this.src;
  }

  /** One stall of the main thread, ms: pauses the view if it is long enough. */
  _stall(ms, kind) {
    if (!this.attached || document.visibilityState !== "visible") return;
    const loading = this._loading || performance.now() < this._graceUntil;
    if (ms < (loading ? this.loadStallMs : this.stallMs)) return;
    this.stalls.push({ ms: Math.round(ms), kind, at: Math.round(performance.now()) });
    this.pause(ms);
  }

  _tick() {
    const now = performance.now();
    const lag = now - this._last - PERIOD_MS;
    this._last = now;
    if (this.paused) {
      this._count();
      // The run's live view no longer needs the thread: show the result again. A new run
      // (past its first frame) starts a light scene: its cloud grows from nothing.
      const newRun = this.watch() && this.frameIndex().scanId !== this._pausedOn && this.drawn();
      if (this._resumeAfterRun && !this.watch()) this.resume("run ended");
      else if (newRun) this.resume("new run");
      return;
    }
    if (this._loading && this.attached && this._hasCanvas()) {
      this._loading = false;
      this._graceUntil = now + this.graceMs;
    }
    this._stall(lag, "timer");
    if (document.visibilityState !== "visible" || !this.attached || now < this._graceUntil) {
      this.strikes = 0;
      this._strikeTimes = [];
      return;
    }
    this.lastLagMs = lag;
    // Long tasks come with short gaps between them: strikes count over the last
    // windowTicks ticks (ticks, not ms: a tick may come seconds late); a lag of over
    // twice lagMs counts twice.
    const marks = this._strikeTimes ?? [];
    marks.push(lag > 2 * this.lagMs ? 2 : lag > this.lagMs ? 1 : 0);
    this._strikeTimes = marks.slice(-this.windowTicks);
    this.strikes = this._strikeTimes.reduce((a, b) => a + b, 0);
    if (this.strikes >= this.maxStrikes) {
      this.stalls.push({ ms: Math.round(lag), kind: "timer", at: Math.round(now) });
      this.pause(lag);
    }
  }

  /** Whether the attached client shows its canvas (the iframe is same-origin). */
  _hasCanvas() {
    try {
      return Boolean(this.frame?.contentDocument?.querySelector("canvas"));
    } catch {
      return true; // not readable (another origin): arm on the grace alone
    }
  }

  /** Frames the server acquired since the pause (the live view's frame index). */
  _count() {
    const now = this.frameIndex();
    const mark = this._mark;
    if (now.index === null || now.index === undefined || !this.watch()) return;
    if (!mark || mark.scanId !== now.scanId || mark.index === null || mark.index === undefined) {
      this.behind += now.index + 1; // a new run since the pause: all of its frames
    } else {
      this.behind += Math.max(0, now.index - mark.index);
    }
    this._mark = now;
    this._renderNote();
  }

  _renderNote() {
    const n = this.behind;
    const held = Math.round(Number(this.note.dataset.lagMs) / 100) / 10;
    this.note.dataset.behind = String(n);
    this.text.textContent = this.watch() || n > 0
      ? `3D view paused: ${n} frame${n === 1 ? "" : "s"} behind`
      : `3D view paused: it held the page ${held} s`;
    this.text.title = `the page fell ${held} s behind while the 3D view rendered; `
      + "the 2D views and the controls go on";
  }
}
