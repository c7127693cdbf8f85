// The 3D view's watchdog: the page's own work (the 2D live view, the controls) must never
// wait on the 3D view. viser's client runs in a same-origin iframe, so Chromium runs it on
// the page's main thread; where WebGL renders in software (no GPU, a busy laptop) it can
// take that thread for seconds at a time. The guard measures the thread's lag (how late
// a timer fires) and, when it stays high while the 3D view is attached, detaches the view
// (src about:blank) and says so over it, with a Resume button that attaches it again
// (viser sends its whole scene to a client that connects); it attaches it again by itself
// when the run's live view ends.
//
// Measured in headless chromium during a 1000-frame scan (see docs/ui.md): the lag of a
// 100 ms timer was ~2.9 s with the view shown, still 0.3-1.2 s with it display:none
// (viser's client keeps decoding its messages), and ~0 s once its src was detached.

const PERIOD_MS = 250;

/** The iframe's src while the guard has detached it. */
export const DETACHED = "about:blank";

export class ViewerGuard {
  /**
   * @param {HTMLIFrameElement} frame the 3D view's iframe.
   * @param {{frameIndex?: () => ({scanId: string|null, index: number|null}), watch?: () => boolean,
   *          lagMs?: number, strikes?: number, windowTicks?: number, graceMs?: number}} opts
   *   frameIndex: the run shown and the index of its last frame (for "N frames behind");
   *   watch: whether the page has live work now (a run in progress): only then it pauses,
   *     and when it ends the view is attached again by itself;
   *   lagMs: a timer this late counts as a strike; strikes: that many within windowTicks ticks pause;
   *   graceMs: no strikes until this long after the (re)attached client drew its canvas.
   */
  constructor(frame, { frameIndex = () => ({ scanId: null, index: null }), watch = () => true, lagMs = 400, strikes = 2, windowTicks = 8, graceMs = 3000 } = {}) {
    this.frame = frame;
    this.frameIndex = frameIndex;
    this.watch = watch;
    this.lagMs = lagMs;
    this.maxStrikes = strikes;
    this.graceMs = graceMs;
    this.windowTicks = windowTicks;
    this.src = null; // the 3D view's address (set by setSrc)
    this.paused = false;
    this.strikes = 0;
    this.lastLagMs = 0;
    this.behind = 0;
    this._mark = null; // {scanId, index} of the last frame counted while paused
    this._graceUntil = 0;
    this._last = performance.now();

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
    resume.addEventListener("click", () => this.resume());
    this.note.append(this.text, resume);
    frame.parentElement.append(this.note);

    document.addEventListener("visibilitychange", () => { this._last = performance.now(); });
    this.timer = setInterval(() => this._tick(), PERIOD_MS);
  }

  /** The 3D view's address: attached at once, or kept for Resume while paused. */
  setSrc(src) {
    this.src = src;
    if (!this.paused) this._attach();
  }

  /** Whether the 3D view is attached (has its src and is not paused). */
  get attached() {
    return Boolean(this.src) && !this.paused;
  }

  /** Detach the 3D view and say why over it. */
  pause(lagMs = this.lastLagMs) {
    if (this.paused) return;
    this.paused = true;
    this.strikes = 0;
    this.behind = 0;
    this._mark = this.frameIndex();
    this.frame.src = DETACHED;
    this.note.dataset.lagMs = String(Math.round(lagMs));
    this.note.hidden = false;
    this._renderNote();
  }

  /** Attach the 3D view again (viser resends its scene on connect). */
  resume() {
    if (!this.paused) return;
    this.paused = false;
    this.note.hidden = true;
    this._attach();
  }

  _attach() {
    if (!this.src) return;
    this.strikes = 0;
    this._strikeTimes = [];
    // Armed graceMs after the client has drawn its canvas (loading viser's bundle and its
    // first scene are long tasks of their own).
    this._graceUntil = Infinity;
    this._loading = true;
    if (this.frame.getAttribute("src") !== this.src) this.frame.src = this.src;
  }

  _tick() {
    const now = performance.now();
    const lag = now - this._last - PERIOD_MS;
    this._last = now;
    if (this.paused) {
      this._count();
      // The run's live view no longer needs the thread: show the result again.
      if (!this.watch()) this.resume();
      return;
    }
    if (this._loading && this.attached && this._hasCanvas()) {
      this._loading = false;
      this._graceUntil = now + this.graceMs;
    }
    if (document.visibilityState !== "visible" || !this.attached || now < this._graceUntil || !this.watch()) {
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
    if (this.strikes >= this.maxStrikes) this.pause(lag);
  }

  /** Whether the attached client shows its canvas (the iframe is same-origin). */
  _hasCanvas() {
    try {
      return Boolean(this.frame.contentDocument?.querySelector("canvas"));
    } catch {
      return true; // not readable (another origin): arm on the grace alone
    }
  }

  /** Frames the server acquired since the pause (the live view's frame index). */
  _count() {
    const now = this.frameIndex();
    const mark = this._mark;
    if (now.index === null || now.index === undefined) return;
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
    this.note.dataset.behind = String(n);
    this.text.textContent = `3D view paused: ${n} frame${n === 1 ? "" : "s"} behind`;
    this.text.title = `the page fell ${Math.round(Number(this.note.dataset.lagMs) / 100) / 10} s behind while the 3D view rendered; `
      + "the 2D live view and the controls go on";
  }
}
