"""viser's web client page as the workstation serves it at ``/viewer/``: the client's
own one-file HTML with one small script added, which dismisses viser's "Software WebGL
rendering detected" notification (issue 15, point 9).

viser shows that notice (``BrowserWarning.tsx``: a Mantine notification that never
closes by itself) on every browser that renders WebGL on the CPU; inside the
workstation's page it covered the 3D view for good, and viser has no option for it.
The script watches the page and hides the notification whose title is exactly that
text; viser's other notices (WebGL unavailable, an outdated browser, a lost
connection) stay. The operator page says itself when the 3D view falls behind.
"""

from __future__ import annotations

import threading
from pathlib import Path

SOFTWARE_NOTICE = "Software WebGL rendering detected"
"""The title of viser's notification that the script hides."""

DISMISS_SCRIPT = """<script>
(() => {
  const title = "__TITLE__";
  const hide = () => {
    for (const el of document.querySelectorAll("body *")) {
      if (el.childElementCount || el.textContent.trim() !== title) continue;
      const box = el.closest('[class*="Notification-root"], [role="alert"]')
        || el.parentElement?.parentElement || el;
      box.style.display = "none";
      box.dataset.stripescanHidden = "software-webgl";
    }
  };
  new MutationObserver(hide).observe(document.documentElement, { childList: true, subtree: true });
})();
</script>
""".replace("__TITLE__", SOFTWARE_NOTICE)
"""Hides the notice as soon as viser adds it (runs before viser's own scripts)."""


def _page(path: Path) -> bytes:
    html = path.read_text(encoding="utf-8")
    head = html.find("<head>")
    if head < 0:
        return (DISMISS_SCRIPT + html).encode("utf-8")
    at = head + len("<head>")
    return (html[:at] + "\n" + DISMISS_SCRIPT + html[at:]).encode("utf-8")


class ViewerPage:
    """viser's ``index.html`` with :data:`DISMISS_SCRIPT` at the top of its head, read
    once per file version (one per app: ``app.state.viewer_page``)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._kept: tuple[str, int, bytes] | None = None

    def html(self, client_index: Path) -> bytes:
        key = (str(client_index), client_index.stat().st_mtime_ns)
        with self._lock:
            kept = self._kept
        if kept is not None and kept[:2] == key:
            return kept[2]
        page = _page(client_index)
        with self._lock:
            self._kept = (*key, page)
        return page

