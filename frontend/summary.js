// The end-of-run summary: a "Last finished" card beside the run bar that stays when a
// queued run takes over the live view (until dismissed or the next run ends), a banner line
// and, only where the operator already allowed them, a browser notification.

import { el, fmt, fmtDuration, fmtInt, showMessage } from "./api.js";
import { runName } from "./live.js";
import { fixedText } from "./names.js";

/** "took 12 s" of a run: from its start to its end (server times). */
function duration(scan) {
  const start = scan.started_at ? Date.parse(scan.started_at) : NaN;
  const end = scan.ended_at ? Date.parse(scan.ended_at) : NaN;
  return Number.isFinite(start) && Number.isFinite(end) ? fmtDuration((end - start) / 1000) : "–";
}

/** What a run is: mode, and the controller of an adaptive run or the exposure of a fixed one. */
function modeText(scan) {
  if (scan.mode === "adaptive") return `adaptive (${scan.controller})`;
  if (scan.mode === "fixed") return fixedText(scan, 2);
  return scan.mode;
}

export class RunSummary {
  /** @param {HTMLElement} after the element the card goes after (the run bar). */
  constructor(after) {
    this.scan = null;
    this.card = el("section", { class: "card run-summary", id: "run-summary", "aria-label": "Last finished run" });
    this.card.hidden = true;
    after.after(this.card);
  }

  /** A run ended: show its summary, say so in the banner (and a notification). */
  ended(scan) {
    this.show(scan);
    const name = runName(scan);
    if (scan.status === "finished") showMessage(`Run ${name} finished: ${fmtInt(scan.frames)} frames, ${fmtInt(scan.points)} points.`, "info");
    if (typeof Notification !== "undefined" && Notification.permission === "granted") {
      try {
        new Notification(`stripescan: run ${scan.status}`, { body: name, tag: `stripescan-${scan.id}` });
      } catch {
        // Notifications may need a service worker here: the banner says it anyway.
      }
    }
  }

  /** Draw the card of a run (ScanPublic). */
  show(scan) {
    this.scan = scan;
    const m = scan.metrics ?? {};
    const rmse = m.truth_rmse_mm === undefined || m.truth_rmse_mm === null ? "–" : `${fmt(m.truth_rmse_mm, 3)} mm`;
    const rows = [
      ["Part", scan.part, "part"],
      ["Mode", modeText(scan), "mode"],
      ["Frames", fmtInt(scan.frames), "frames"],
      ["R_eff", fmt(m.R_eff, 3), "reff"],
      ["R_in", fmt(m.R_in, 3), "rin"],
      ["Points", fmtInt(scan.points), "points"],
      ["Truth RMSE", rmse, "rmse"],
      ["Duration", duration(scan), "duration"],
    ];
    const close = el("button", { type: "button", class: "btn small run-summary-close", title: "dismiss", "aria-label": "Dismiss the summary" }, "×");
    close.addEventListener("click", () => this.dismiss());
    this.card.dataset.scan = scan.id;
    this.card.dataset.status = scan.status;
    this.card.replaceChildren(
      el("div", { class: "card-head" },
        el("h3", {}, "Last finished"),
        el("span", { class: "run-summary-name", title: `run ${scan.id}` }, runName(scan)),
        el("span", { class: "badge", "data-status": scan.status, "data-field": "status" }, scan.status),
        close),
      el("dl", { class: "run-summary-grid" },
        ...rows.flatMap(([label, value, key]) => [el("dt", {}, label), el("dd", { "data-field": key }, value)])),
    );
    if (scan.error) this.card.title = scan.error;
    else this.card.removeAttribute("title");
    this.card.hidden = false;
  }

  dismiss() {
    this.card.hidden = true;
    this.scan = null;
  }
}
