"""``stripescan bench --viewers N``: what N websocket viewers cost a scan's frame rate.

A workstation is started as an operator starts it (``stripescan serve`` in a child
process, scans at the camera's rate, no 3D viewer); scans of a plate run in turns
without and with N viewers that connect before the first frame and read every
message. The figure is the scan loop's own rate (``loop_fps`` of its report: frames
over the acquisition's wall time, the final surface left out). The viewers run in
this process, on the same machine: what they cost the box is in the figure too,
kept small (they count messages and do not parse them). docs/benchmarks.md, "Load".
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from websockets.sync.client import connect

SCAN: dict[str, Any] = {"part": "plate_matt_ceramic", "start_mm": 5.0, "stop_mm": 45.0,
                        "step_mm": 0.2}
"""201 adaptive frames: about 4 s at the camera's 54 fps."""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class _Server:
    """The workstation in a child process."""

    proc: subprocess.Popen[bytes]
    base_url: str

    def request(self, method: str, path: str, body: Any = None) -> Any:
        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(self.base_url + path, data=data, method=method,
                                     headers={"Content-Type": "application/json"})
        with urllib.request.urlopen(req, timeout=30) as resp:  # noqa: S310 (loopback)
            return json.loads(resp.read() or b"null")

    def cpu_s(self) -> float | None:
        """CPU time the workstation's process has used so far (Linux /proc), s."""
        try:
            fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            return None
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)


def _start_server(data_dir: Path, *, scan_process: bool = False) -> _Server:
    port = _free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("STRIPESCAN_")}
    env["STRIPESCAN_VIEWER"] = "false"
    env["STRIPESCAN_SCAN_PROCESS"] = "1" if scan_process else "0"
    proc = subprocess.Popen(
        [sys.executable, "-m", "stripescan", "serve", "--port", str(port), "--viser-port",
         str(_free_port()), "--data-dir", str(data_dir), "--log-level", "warning"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    server = _Server(proc, f"http://127.0.0.1:{port}")
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"the workstation exited with {proc.returncode} at start")
        try:
            server.request("GET", "/api/health")
            return server
        except OSError:
            time.sleep(0.2)
    server.stop()
    raise RuntimeError("the workstation did not answer within 90 s")


class _Viewer(threading.Thread):
    """A websocket client that reads (and counts) every message until the run ends."""

    def __init__(self, url: str, connected: threading.Barrier) -> None:
        super().__init__(daemon=True)
        self.url, self.connected = url, connected
        self.messages, self.error = 0, ""

    def run(self) -> None:
        try:
            with connect(self.url, max_size=None, open_timeout=30) as ws:
                self.connected.wait(60)
                for message in ws:
                    self.messages += 1
                    if isinstance(message, str) and message.startswith('{"type":"end"'):
                        return
        except Exception as exc:  # reported in the result
            self.error = f"{type(exc).__name__}: {exc}"


def _wait_ended(server: _Server, scan_id: str, timeout_s: float = 300) -> Any:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        scan = server.request("GET", f"/api/scans/{scan_id}")
        if scan["status"] not in ("queued", "running"):
            return scan
        time.sleep(0.25)
    raise RuntimeError(f"scan {scan_id} did not end within {timeout_s:.0f} s")


def _own_cpu_s() -> float:
    """CPU time of this process (the viewers and the polling), s."""
    t = os.times()
    return t.user + t.system


def scan_frames(server: _Server, scan_id: str) -> int:
    return int(server.request("GET", f"/api/scans/{scan_id}")["frames"])


def _one_run(server: _Server, viewers: int) -> dict[str, Any]:
    """One scan watched by ``viewers`` clients from before its first frame."""
    blocker = server.request("POST", "/api/scans", {"part": "plate_matt_ceramic",
                                                    "step_mm": 0.2})
    scan = server.request("POST", "/api/scans", SCAN)
    connected = threading.Barrier(viewers + 1)
    ws_base = server.base_url.replace("http://", "ws://")
    clients = [_Viewer(f"{ws_base}/ws/scans/{scan['id']}", connected) for _ in range(viewers)]
    for c in clients:
        c.start()
    if viewers:
        connected.wait(60)
    server.request("POST", f"/api/scans/{blocker['id']}/abort")  # the watched scan starts
    cpu0, mine0 = server.cpu_s(), _own_cpu_s()
    _wait_ended(server, scan["id"])
    cpu1, mine1 = server.cpu_s(), _own_cpu_s()
    for c in clients:
        c.join(60)
    report = server.request("GET", f"/api/scans/{scan['id']}/files/report.json")
    errors = [c.error for c in clients if c.error]
    frames = scan_frames(server, scan["id"])
    cpu_ms = None if cpu0 is None or cpu1 is None else round(1e3 * (cpu1 - cpu0) / frames, 2)
    return {"viewers": viewers, "loop_fps": round(float(report["metrics"]["loop_fps"]), 2),
            "frames": frames, "server_cpu_ms_per_frame": cpu_ms,
            "viewers_cpu_ms_per_frame": round(1e3 * (mine1 - mine0) / frames, 2),
            "messages_per_viewer": round(sum(c.messages for c in clients) / viewers, 1)
            if viewers else 0, "viewer_errors": errors[:3]}


def headless_fps(repeats: int = 3) -> dict[str, Any]:
    """The same scan (:data:`SCAN`, adaptive) by ``run_scan`` in this process, no
    service: paced at the camera's rate as the served one, and as fast as it goes."""
    from stripescan.parts import load_part
    from stripescan.scan import ScanConfig, run_scan

    part = load_part(str(SCAN["part"]))
    config = ScanConfig(**SCAN)
    out: dict[str, Any] = {}
    for name, realtime in (("paced", True), ("unpaced", False)):
        fps = sorted(float(run_scan(config, part=part, realtime=realtime).metrics["loop_fps"])
                     for _ in range(repeats))
        out[f"headless_{name}_fps_median"] = round(fps[len(fps) // 2], 2)
        out[f"headless_{name}_fps"] = [round(f, 2) for f in fps]
    return out


def side_by_side(viewers: int, pairs: int = 3) -> dict[str, Any]:
    """The headless loop, and the served loop without and with ``viewers`` viewers, the
    scan in the service's process and in a process of its own (``scan_process``)."""
    out: dict[str, Any] = {"viewers": viewers, **headless_fps()}
    for mode in (False, True):
        load = load_benchmark(viewers, pairs, scan_process=mode)
        key = "process" if mode else "thread"
        out[key] = load
        out[f"{key}_served_vs_headless"] = round(
            load["fps_alone_median"] / out["headless_paced_fps_median"], 3)
    return out


def load_benchmark(viewers: int, pairs: int = 3, *, scan_process: bool = False) -> dict[str, Any]:
    """Scans in turns without and with ``viewers`` viewers; each condition's median
    and best loop frame rate, and the drop between the medians."""
    with tempfile.TemporaryDirectory(prefix="stripescan-load-") as tmp:
        server = _start_server(Path(tmp) / "data", scan_process=scan_process)
        try:
            _one_run(server, 0)  # warm-up: model, part, caches
            runs = []
            for _ in range(pairs):
                runs.append(_one_run(server, 0))
                runs.append(_one_run(server, viewers))
        finally:
            server.stop()
    alone = sorted(r["loop_fps"] for r in runs if r["viewers"] == 0)
    watched = sorted(r["loop_fps"] for r in runs if r["viewers"] == viewers)
    median = lambda xs: xs[len(xs) // 2]  # noqa: E731
    cpu = lambda n: median(sorted(r["server_cpu_ms_per_frame"] or 0.0  # noqa: E731
                                  for r in runs if r["viewers"] == n))
    return {"viewers": viewers, "fps_alone_median": median(alone), "fps_alone_best": alone[-1],
            "server_cpu_ms_per_frame_alone": cpu(0),
            "server_cpu_ms_per_frame_watched": cpu(viewers),
            "viewers_cpu_ms_per_frame": median(sorted(r["viewers_cpu_ms_per_frame"]
                                                      for r in runs if r["viewers"] == viewers)),
            "fps_watched_median": median(watched), "fps_watched_best": watched[-1],
            "kept": round(median(watched) / median(alone), 3), "runs": runs}
