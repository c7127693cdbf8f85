"""Truth RMSE on the points two runs share, and a comparison's verdict (issue 23).

Plain truth RMSE is not neutral across point sets: a run that measures only the easy
columns of a part (dull, well lit) reads better than one that also measures the hard
ones (shiny, steep). Two runs of the same part over the same stage positions are
therefore also compared on the (profile, column) pairs both measured: a point is
keyed by its frame's stage position (to the micrometre) and the camera column of its
centre (cloud.ply's ``column``); a key measured more than once by one run (a
multi-exposure profile is merged to one) takes its mean squared error.

The difference of two runs' matched RMSE gets a 95 % interval by a bootstrap over
profiles (:func:`matched_difference`): errors are correlated along a profile (one
exposure, one speckle pattern), so whole profiles are resampled, not points. The
verdict of a comparison (:func:`comparison_verdict`) names the run to pick: the run
whose matched RMSE is lower than every other run's, each pair on its own shared
points, by an interval that excludes zero; else "no clear winner", with the run of
the lowest plain truth RMSE and the rival it does not beat.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from stripescan.recording.records import FrameRecord

_COLUMN_BITS = 20
"""Columns below 2**20 (a million): a key is stage_um << 20 | column."""

BOOTSTRAP = 2000
"""Resamples of the profile bootstrap."""

MATCHED_KEY = "_matched"
"""A study row's :class:`MatchedRun` until :func:`match_rows` turns it into columns."""


@dataclass(frozen=True)
class MatchedRun:
    """One run's points reduced to what matching needs.

    Attributes:
        keys: (K,) int64 sorted unique (profile, column) keys.
        mse: (K,) mean squared truth error of each key, mm^2.
        profiles: (K,) int64 the profile (stage position, um) of each key.
    """

    keys: npt.NDArray[np.int64]
    mse: npt.NDArray[np.float64]
    profiles: npt.NDArray[np.int64]


def matched_run(stage_mm: npt.ArrayLike, columns: npt.ArrayLike,
                errors_mm: npt.ArrayLike) -> MatchedRun:
    """A run's keyed errors from each point's stage position (mm), camera column and
    signed truth error (mm); points without a finite error are left out.

    Raises:
        ValueError: the three arrays differ in length, or a column is out of range.
    """
    stage = np.asarray(stage_mm, dtype=np.float64).ravel()
    cols = np.asarray(columns, dtype=np.int64).ravel()
    err = np.asarray(errors_mm, dtype=np.float64).ravel()
    if not stage.size == cols.size == err.size:
        raise ValueError(f"stage_mm, columns and errors_mm differ in length: "
                         f"{stage.size}, {cols.size}, {err.size}")
    if cols.size and (cols.min() < 0 or cols.max() >= 1 << _COLUMN_BITS):
        raise ValueError(f"columns must lie in [0, {1 << _COLUMN_BITS}), got "
                         f"{cols.min()}..{cols.max()}")
    ok = np.isfinite(err) & np.isfinite(stage)
    profile = np.round(stage[ok] * 1000.0).astype(np.int64)
    keys = (profile << _COLUMN_BITS) | cols[ok]
    uniq, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    mse = np.bincount(inverse, weights=err[ok] ** 2, minlength=uniq.size) / counts
    return MatchedRun(keys=uniq, mse=mse, profiles=uniq >> _COLUMN_BITS)


def run_points(records: Sequence[FrameRecord], props: Mapping[str, npt.ArrayLike],
               errors_mm: npt.ArrayLike) -> MatchedRun:
    """:func:`matched_run` of a run's points: ``props`` its cloud's ``frame`` and
    ``column`` (cloud.ply or :attr:`ScanResult.point_props`), ``records`` its frames.

    Raises:
        ValueError: the cloud has no ``column`` (written before issue 23) or names a
            frame the records do not have.
    """
    if "column" not in props:
        raise ValueError("the cloud has no 'column' property (a run recorded before "
                         "matched errors): reprocess it to compare it point by point")
    stage_of = {r.index: r.stage_mm for r in records}
    frames = np.asarray(props["frame"], dtype=np.int64)
    try:
        stage = np.array([stage_of[int(f)] for f in frames], dtype=np.float64)
    except KeyError as exc:
        raise ValueError(f"the cloud names frame {exc.args[0]}, which frames.csv lacks") from None
    return matched_run(stage, props["column"], errors_mm)


def _shared(a: MatchedRun, b: MatchedRun) -> tuple[npt.NDArray[np.float64],
                                                    npt.NDArray[np.float64],
                                                    npt.NDArray[np.int64]]:
    _, ia, ib = np.intersect1d(a.keys, b.keys, assume_unique=True, return_indices=True)
    return a.mse[ia], b.mse[ib], a.profiles[ia]


def matched_rmse(a: MatchedRun, b: MatchedRun) -> dict[str, Any]:
    """The two runs' truth RMSE on the keys both measured, mm, and how many they share
    (``shared``; ``shared_of_a`` and ``shared_of_b``: as a share of each run's keys)."""
    ea, eb, _ = _shared(a, b)
    n = int(ea.size)
    return {"rmse_a_mm": float(np.sqrt(ea.mean())) if n else None,
            "rmse_b_mm": float(np.sqrt(eb.mean())) if n else None, "shared": n,
            "shared_of_a": n / a.keys.size if a.keys.size else None,
            "shared_of_b": n / b.keys.size if b.keys.size else None}


def matched_difference(a: MatchedRun, b: MatchedRun, *, confidence: float = 0.95,
                       seed: int = 0) -> dict[str, Any]:
    """``rmse_a - rmse_b`` on the shared keys, mm, with its bootstrap interval over
    profiles (module doc): ``{"difference_mm", "low_mm", "high_mm", "profiles", ...}``
    plus :func:`matched_rmse`'s figures; the interval is None with fewer than two
    shared profiles."""
    out = matched_rmse(a, b)
    ea, eb, prof = _shared(a, b)
    out.update(difference_mm=None, low_mm=None, high_mm=None, profiles=0)
    if not ea.size:
        return out
    _, group = np.unique(prof, return_inverse=True)
    sa, sb, cnt = (np.bincount(group, weights=w) for w in (ea, eb, np.ones_like(ea)))
    out["profiles"] = int(cnt.size)
    out["difference_mm"] = out["rmse_a_mm"] - out["rmse_b_mm"]
    if cnt.size < 2:
        return out
    rng = np.random.default_rng(seed)
    pick = rng.integers(0, cnt.size, size=(BOOTSTRAP, cnt.size))
    n = cnt[pick].sum(axis=1)
    diff = np.sqrt(sa[pick].sum(axis=1) / n) - np.sqrt(sb[pick].sum(axis=1) / n)
    tail = 50.0 * (1.0 - confidence)
    out["low_mm"], out["high_mm"] = (float(v) for v in np.percentile(diff, [tail, 100 - tail]))
    return out


def comparison_verdict(runs: Mapping[str, MatchedRun],
                       truth_rmse_mm: Mapping[str, float | None]) -> dict[str, Any]:
    """Which run of a comparison to pick, and why (module doc).

    A run is picked when its matched truth RMSE is lower than every other run's on
    the points each pair shares, by a 95 % interval that excludes zero. Otherwise
    there is no clear winner; the text names the run with the lowest plain truth
    RMSE and the rival it does not beat.

    Args:
        runs: each run's keyed errors, by label.
        truth_rmse_mm: each run's plain truth RMSE (None: no truth).

    Returns:
        ``{"pick": label | None, "metric": "matched truth RMSE", "text": str,
        "against": [{label, difference_mm, low_mm, high_mm, shared, ...}]}``: the
        picked (else the plainly best) run's matched differences against every
        other run (negative: it is better).
    """
    known = {k: float(v) for k, v in truth_rmse_mm.items() if v is not None and k in runs}
    if len(known) < 2:
        return {"pick": None, "metric": "matched truth RMSE", "against": [],
                "text": "no verdict: fewer than two runs with a truth RMSE (a simulated "
                        "part's runs have one)"}
    um = 1000.0
    against = {k: [{"label": j, **matched_difference(runs[k], runs[j])} for j in known if j != k]
               for k in known}
    wins = [k for k, rows in against.items()
            if all(d["high_mm"] is not None and d["high_mm"] < 0 for d in rows)]
    if wins:
        best = wins[0]
        close = max(against[best], key=lambda d: d["high_mm"])
        text = (f"pick {best}: lower truth RMSE than every other run on the points both "
                f"measured; closest {close['label']}, by {-close['difference_mm'] * um:.2f} "
                f"um (95 % interval {-close['high_mm'] * um:.2f} to "
                f"{-close['low_mm'] * um:.2f} um)")
        return {"pick": best, "metric": "matched truth RMSE", "text": text,
                "against": against[best]}
    best = min(known, key=lambda k: known[k])
    lost = [d for d in against[best] if d["high_mm"] is None or d["high_mm"] >= 0]
    rival = min(lost, key=lambda d: abs(d["difference_mm"] or 0.0))
    span = ("no interval: fewer than two shared profiles" if rival["low_mm"] is None else
            f"95 % interval {rival['low_mm'] * um:+.2f} to {rival['high_mm'] * um:+.2f} um")
    text = (f"no clear winner: {best} has the lowest truth RMSE, but on the points it "
            f"shares with {rival['label']} the difference is "
            f"{(rival['difference_mm'] or 0.0) * um:+.2f} um ({span})")
    return {"pick": None, "metric": "matched truth RMSE", "text": text,
            "against": against[best]}


def match_rows(rows: Sequence[dict[str, Any]], *,
               reference: str | None) -> list[dict[str, Any]]:
    """A study's rows with the matched truth RMSE against ``reference``'s run of the same
    part, variant and seed: ``matched_rmse_mm`` (the row's RMSE on the (profile,
    column) pairs both measured), ``matched_reference_rmse_mm`` (the reference's on
    them) and ``matched_shared`` (how many); the rows' :data:`MATCHED_KEY` is dropped
    (study.csv keeps numbers only). The reference's own row gets none, nor does any
    row without a ``reference``."""
    runs = {(r["part"], r["variant"], r["label"], int(r["seed"])): r.get(MATCHED_KEY)
            for r in rows}
    out = []
    for r in rows:
        row = {k: v for k, v in r.items() if k != MATCHED_KEY}
        own = r.get(MATCHED_KEY)
        ref = runs.get((r["part"], r["variant"], reference, int(r["seed"])))
        if reference is not None and r["label"] != reference and own is not None \
                and ref is not None:
            m = matched_rmse(own, ref)
            row.update(matched_rmse_mm=m["rmse_a_mm"], matched_reference_rmse_mm=m["rmse_b_mm"],
                       matched_shared=m["shared"])
        out.append(row)
    return out
