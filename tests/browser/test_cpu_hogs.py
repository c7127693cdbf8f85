"""The CPU hogs the loaded browser suite runs beside it (tests/browser/cpuhogs.py): they
burn CPU at the tests' priority while a test runs, and nothing of them outlives the session,
whether it ends normally, fails or is killed."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest
from tests.browser import cpuhogs
from tests.browser.conftest import ROOT, wait_until

GROWTH_S = 0.3
"""CPU time each hog must gain while the test watches, s (a hog on a shared 2-core box
still gets a good share of a core)."""


def _all_grew(hogs: cpuhogs.CpuHogs, before: list[float]) -> bool:
    return all(now - then >= GROWTH_S for now, then in zip(hogs.cpu_seconds(), before, strict=True))


def test_hogs_burn_cpu_at_our_priority_and_are_reaped() -> None:
    with cpuhogs.running(2) as hogs:
        pids = hogs.pids
        assert len(set(pids)) == 2
        for pid in pids:
            assert cpuhogs.state_of(pid) in {"R", "S"}
            assert os.getpriority(os.PRIO_PROCESS, pid) == os.getpriority(os.PRIO_PROCESS, 0)
        before = hogs.cpu_seconds()
        assert min(before) >= cpuhogs.READY_CPU_S * 0.5  # they said so: they had burnt some
        wait_until(lambda: _all_grew(hogs, before), timeout_s=60, what="the hogs' CPU time")
    assert [cpuhogs.state_of(pid) for pid in pids] == [None, None]  # killed and reaped


def test_a_failing_session_still_kills_its_hogs() -> None:
    pids: list[int] = []
    with pytest.raises(RuntimeError, match="a test failed"):
        with cpuhogs.running(1) as hogs:
            pids = hogs.pids
            raise RuntimeError("a test failed")
    assert pids and [cpuhogs.state_of(pid) for pid in pids] == [None]


def test_a_hog_whose_session_was_killed_ends_by_itself() -> None:
    # The session dies without running any finally (os._exit, as after SIGKILL).
    code = textwrap.dedent("""
        import os
        from tests.browser import cpuhogs
        with cpuhogs.running(1) as hogs:
            print(hogs.pids[0], flush=True)
            os._exit(0)
    """)
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=120, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.returncode == 0, done.stderr
    pid = int(done.stdout)
    # Gone, or a zombie its new parent has not reaped yet: either way it burns nothing.
    wait_until(lambda: cpuhogs.state_of(pid) in {None, "Z"}, timeout_s=30,
               what=f"orphaned hog {pid} ending")


@pytest.mark.browser
def test_the_sessions_hogs_run_beside_the_tests(cpu_hogs: cpuhogs.CpuHogs | None) -> None:
    if cpu_hogs is None:
        pytest.skip(f"{cpuhogs.ENV} is not 1: the suite runs without CPU hogs")
    assert len(cpu_hogs.pids) == os.cpu_count()
    for pid in cpu_hogs.pids:
        assert cpuhogs.state_of(pid) in {"R", "S"}
        assert os.getpriority(os.PRIO_PROCESS, pid) == os.getpriority(os.PRIO_PROCESS, 0)
    before = cpu_hogs.cpu_seconds()
    wait_until(lambda: _all_grew(cpu_hogs, before), timeout_s=60,
               what="the session's hogs' CPU time")
