// The picture of a run's last frame, kept by the workstation when the run ended
// (GET /api/scans/{id}/preview and /preview.png): an ended run's stripe image stays drawn,
// and an old run opened from History shows its last frame.

import { api, getToken } from "./api.js";

/** The run's last frame: {meta (PreviewMessage), bitmap}, or null when it has none (a
 * run that took no frame, or one from before the workstation kept pictures). */
export async function loadLastFrame(scanId) {
  const base = `/api/scans/${encodeURIComponent(scanId)}`;
  let meta;
  try {
    meta = await api.get(`${base}/preview`);
  } catch {
    return null; // 404: no picture; the view keeps what it shows
  }
  const token = getToken();
  const resp = await fetch(`${base}/preview.png`, { headers: token ? { "X-Stripescan-Token": token } : {} });
  if (!resp.ok) return null;
  try {
    return { meta, bitmap: await createImageBitmap(await resp.blob()) };
  } catch {
    return null;
  }
}
