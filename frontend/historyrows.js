// History's rows, as markup only: a row holds no handler and no run object, only its
// run's id and each control's data-action, so what it does is decided when it is used,
// from the run store's current run (history.js delegates every click to the table).
// Two rows with the same markup are the same row, which is what patchRow compares.

import { ACTIVE, FILE_NAMES, el, fileUrl, fmt, fmtDuration, fmtInt } from "./api.js";
import { exposureText, runColor, runName, stepName } from "./names.js";

/** The exports of a run: [file, the run file it is made from, link text, what it is]. */
const EXPORTS = [
  ["mesh.stl", "mesh.ply", "stl", "the surface as binary STL"],
  ["cloud.csv", "cloud.ply", "xyz", "the points as CSV"],
];

const REPROCESS_CHOICES = [
  ["", "Reprocess…"],
  ["gf/gravity", "GF widths"],
  ["bpnn/steger", "Steger centres"],
  ["gf/steger", "GF + Steger"],
  ["bpnn/gravity", "BPNN + gravity"],
];

function exportUrl(scanId, name) {
  return `/api/scans/${encodeURIComponent(scanId)}/export/${encodeURIComponent(name)}`;
}

export function when(iso) {
  if (!iso) return "–";
  const d = new Date(iso);
  const today = new Date();
  const time = d.toLocaleTimeString("en-GB", { hour: "2-digit", minute: "2-digit", second: "2-digit" });
  return d.toDateString() === today.toDateString() ? time : `${d.toLocaleDateString("en-CA")} ${time}`;
}

/** Bytes as "812 kB", "23.4 MB", "1.20 GB" (decimal units, as df -H). */
export function fmtBytes(n) {
  if (!Number.isFinite(n)) return "–";
  if (n >= 1e9) return `${(n / 1e9).toFixed(2)} GB`;
  if (n >= 1e6) return `${(n / 1e6).toFixed(1)} MB`;
  return `${Math.round(n / 1e3)} kB`;
}

/** How long a run took (or has taken so far), s; null before it started. */
function durationS(scan) {
  if (!scan.started_at) return null;
  const end = scan.ended_at ? new Date(scan.ended_at) : new Date();
  return (end - new Date(scan.started_at)) / 1000;
}

function bandText(scan) {
  const band = scan.config?.band_px;
  return Array.isArray(band) && band.length === 2 ? `${fmt(band[0], 1)}–${fmt(band[1], 1)} px` : "–";
}

/** The runs in display order: each comparison's runs together (in the order they were
 * queued), where its newest run falls; a header row of the group before them. */
export function grouped(scans) {
  const groups = new Map();
  for (const s of scans) {
    if (!s.comparison_id) continue;
    if (!groups.has(s.comparison_id)) groups.set(s.comparison_id, []);
    groups.get(s.comparison_id).push(s);
  }
  const out = [];
  const done = new Set();
  for (const s of scans) {
    if (!s.comparison_id) {
      out.push({ key: s.id, scan: s });
      continue;
    }
    if (done.has(s.comparison_id)) continue;
    done.add(s.comparison_id);
    const members = groups.get(s.comparison_id).slice().reverse();
    out.push({ key: `group-${s.comparison_id}`, group: s.comparison_id, members });
    for (const m of members) out.push({ key: m.id, scan: m });
  }
  return out;
}

export function groupRow({ group, members }) {
  const parts = [...new Set(members.map((m) => m.part))].join(", ");
  const labels = members.map((m) => m.label || m.mode).join(", ");
  const open = el("button", {
    type: "button", class: "btn small", dataset: { action: "open-comparison" },
    title: "open these runs in Compare",
  }, "Open comparison");
  return el("tr", { class: "group-row", dataset: { comparisonId: group } },
    el("td", { class: "sel" }),
    el("td", { colspan: "15" },
      el("span", { class: "group-title" }, `Comparison · ${parts}`),
      ` · ${members.length} run${members.length === 1 ? "" : "s"} here (${labels}) · `,
      el("span", { class: "id" }, group.slice(0, 8)), " ", open));
}

function fileLinks(s) {
  const files = s.files_deleted_at
    ? [el("span", { class: "muted small", title: `clouds, meshes and frames deleted ${when(s.files_deleted_at)}; metrics kept` }, "files deleted"), " "]
    : [];
  files.push(...FILE_NAMES.map((name) =>
    s.files?.includes(name)
      ? el("a", {
        href: fileUrl(s.id, name), download: `${s.id.slice(0, 8)}-${name}`,
        title: `download ${name}`, dataset: { file: name },
      }, { "cloud.ply": "cloud", "mesh.ply": "mesh", "report.json": "report", "frames.csv": "csv" }[name])
      : null,
  ));
  // The same cloud and mesh in other formats (GET /api/scans/{id}/export/{name}; units mm).
  files.push(...EXPORTS.map(([name, from, text, what]) =>
    s.files?.includes(from)
      ? el("a", {
        href: exportUrl(s.id, name), download: `${s.id.slice(0, 8)}-${name}`,
        title: `download ${what} (mm)`, dataset: { file: name },
      }, text)
      : null,
  ));
  return files;
}

/** A destructive action's button: its first click arms it (the confirm text), kept by
 * run id and action in History, so a redraw shows it armed still. */
function armedButton({ action, text, confirm, title }, armed) {
  return el("button", {
    type: "button", class: armed ? "btn small confirm" : "btn small", dataset: { action }, title,
  }, armed ? confirm : text);
}

function actionsCell(s, { station, armed }) {
  const active = ACTIVE.has(s.status);
  const actions = el("td", { class: "actions-cell" });
  actions.append(el("button", { type: "button", class: "btn link", dataset: { action: "open" }, title: "show in the Scan view" }, active ? "watch" : "view"));
  // Another station's run of a shared history (docs/deployment.md): listed, not acted on.
  if (station && s.station && s.station !== station) {
    actions.append(el("span", { class: "muted small", dataset: { station: s.station },
      title: `made on station ${s.station}: its files are kept there, and only it changes or deletes the run` }, `on ${s.station}`));
    return actions;
  }
  if (active) {
    actions.append(el("button", { type: "button", class: "btn small danger", dataset: { action: "abort" } }, "Abort"));
    return actions;
  }
  if (s.config?.keep_frames && !s.files_deleted_at) {
    actions.append(el("select", {
      class: "btn small", "aria-label": `reprocess run ${runName(s)}`,
      title: "replay this run's kept frames with other processing settings (a new run)",
      dataset: { action: "reprocess" },
    }, ...REPROCESS_CHOICES.map(([value, text]) => el("option", { value }, text))));
  }
  if (!s.files_deleted_at && (s.files?.includes("cloud.ply") || s.files?.includes("mesh.ply"))) {
    actions.append(armedButton({ action: "delete-files", text: "Delete files", confirm: "Confirm: delete files",
      title: "delete this run's clouds, meshes and frames; keep its row and metrics" }, armed === "delete-files"));
  }
  actions.append(armedButton({ action: "delete", text: "Delete", confirm: "Confirm delete",
    title: "delete this run and its files" }, armed === "delete"));
  return actions;
}

function statusCell(s, verdict) {
  const cell = el("td", {}, el("span", { class: "badge", dataset: { status: s.status } }, s.status));
  if (s.status === "running") cell.append(` ${Math.round((s.progress ?? 0) * 100)} %`);
  if (s.error) cell.append(el("span", { class: "err", title: s.error }, s.error));
  if (verdict && verdict.measured) {
    const word = verdict.ok === true ? "OK" : verdict.ok === false ? "NG" : "not measured";
    cell.append(" ", el("span", { class: `badge job-verdict ${verdict.ok ? "ok" : "ng"}`,
      title: `job ${verdict.job}`, dataset: { verdict: word } }, word));
  }
  return cell;
}

/** A run's row. `look`: {selected, armed (the action armed, or null), verdict, station}. */
export function runRow(s, look) {
  const m = s.metrics ?? {};
  const check = el("input", {
    type: "checkbox", "aria-label": `select run ${runName(s)}`,
    dataset: { testid: `select-${s.id}`, action: "select" }, checked: look.selected,
  });
  return el(
    "tr",
    { dataset: { scanId: s.id, status: s.status }, class: look.selected ? "selected" : null },
    el("td", { class: "sel" }, check),
    el("td", { class: "run-cell", title: `${runName(s)}\nrun ${s.id}` },
      el("span", { class: "run-swatch", style: `background:${runColor(s)}` }),
      el("span", { class: "run-name" }, runName(s)), el("br"),
      el("span", { class: "id" }, s.id.slice(0, 8)),
      s.comparison_id ? el("span", { class: "id" }, ` · comparison ${s.comparison_id.slice(0, 8)}`) : null,
      s.config?.reprocess
        ? el("span", { class: "id", dataset: { source: s.config.reprocess.source_id } }, ` · reprocessed from ${s.config.reprocess.source_id.slice(0, 8)}`)
        : null),
    statusCell(s, look.verdict),
    el("td", {}, when(s.started_at ?? s.created_at)),
    el("td", { class: "num", dataset: { col: "duration" } }, s.ended_at || !s.started_at ? fmtDuration(durationS(s)) : "…"),
    el("td", { class: "num", dataset: { col: "exposure" }, title: s.mode === "fixed" ? "exposure" : "start exposure" }, exposureText(s, 2)),
    el("td", { class: "num", dataset: { col: "step" } }, stepName(s)),
    el("td", { class: "num", dataset: { col: "band" } }, bandText(s)),
    el("td", { class: "num" }, fmtInt(s.frames)),
    el("td", { class: "num" }, fmtInt(s.points)),
    el("td", { class: "num" }, fmt(m.R_eff, 3)),
    el("td", { class: "num" }, fmt(m.R_in, 3)),
    el("td", { class: "num" }, fmt(m.truth_rmse_mm, 3)),
    el("td", { class: "num", dataset: { col: "disk" }, title: `${s.disk_bytes ?? 0} bytes on disk` }, fmtBytes(s.disk_bytes ?? NaN)),
    el("td", { class: "files" }, fileLinks(s)),
    actionsCell(s, look),
  );
}

/** Make a kept row like a freshly built one: its attributes, and each cell whose markup
 * differs (cells that did not change stay the same elements, so a click on them lands;
 * rows carry no handlers, so equal markup is an equal cell). */
export function patchRow(tr, fresh) {
  for (const { name } of [...tr.attributes]) if (!fresh.hasAttribute(name)) tr.removeAttribute(name);
  for (const { name, value } of [...fresh.attributes]) if (tr.getAttribute(name) !== value) tr.setAttribute(name, value);
  const cells = [...fresh.children];
  cells.forEach((cell, i) => {
    const old = tr.children[i];
    if (!old) tr.append(cell);
    else if (old.outerHTML !== cell.outerHTML) old.replaceWith(cell);
  });
  while (tr.children.length > cells.length) tr.lastElementChild.remove();
}
