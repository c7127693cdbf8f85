"""The scripts in examples/ that make the docs' figures keep working."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).resolve().parents[1] / "examples").glob("*.py"))


@pytest.mark.parametrize("script", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_starts_and_explains_itself(script: Path) -> None:
    out = subprocess.run([sys.executable, str(script), "--help"], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("usage:")


def test_table1_runs_end_to_end_on_a_quick_setting(tmp_path: Path) -> None:
    script = next(p for p in EXAMPLES if p.stem == "table1")
    out = subprocess.run([sys.executable, str(script), "--quick", "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    text = (tmp_path / "table1.md").read_text()
    assert "| ASW GF (px) |" in text and "| ASW BPNN (px) |" in text
    assert (tmp_path / "fig10_widths.png").stat().st_size > 1000


@pytest.mark.slow
def test_results_runs_its_study_end_to_end_on_a_quick_setting(tmp_path: Path) -> None:
    """examples/results.py --quick: the study runner on a 2-worker LocalCluster, every run
    label on the four parts, 2 seeds; its table has a row per part and label."""
    from stripescan.experiments.study import known_labels

    script = next(p for p in EXAMPLES if p.stem == "results")
    out = subprocess.run([sys.executable, str(script), "--quick", "--seeds", "2",
                          "--out", str(tmp_path / "docs"), "--runs", str(tmp_path / "runs")],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    text = (tmp_path / "docs" / "results.md").read_text()
    for part in ("aluminum_stamped", "mickey_mouse", "brown_convex", "pink_concave"):
        assert f"| {part} | Ta | 2 |" in text and f"| {part} | adaptive | 2 |" in text
    with open(tmp_path / "runs" / "study.csv", newline="") as fh:
        lines = fh.read().splitlines()
    assert len(lines) == 1 + 4 * len(known_labels()) * 2  # header, parts x labels x seeds


def test_sensitivity_says_a_conclusion_holds_only_where_every_setting_agrees() -> None:
    """examples/sensitivity.py's verdicts on synthetic rows: adaptive's R_eff is 0.10 above
    Ta's with small scatter in every setting but one, where the two are equal; its truth
    RMSE never differs from Ta's beyond the seeds' scatter."""
    import importlib.util

    script = next(p for p in EXAMPLES if p.stem == "sensitivity")
    spec = importlib.util.spec_from_file_location("sensitivity", script)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    names = [v.name for v in mod.VARIANTS]
    rows = []
    for part in mod.PARTS:
        for variant in names:
            for seed in range(5):
                jitter = 0.004 * ((seed * 7919) % 5 - 2)
                for label in ("adaptive", "Ta"):
                    gain = 0.10 if label == "adaptive" and variant != "blooming_0" else 0.0
                    rows.append({"part": part, "variant": variant, "label": label, "seed": seed,
                                 "R_eff": 0.6 + gain + jitter,
                                 "truth_rmse_mm": 0.010 + 0.001 * ((seed + (label == "Ta")) % 3 - 1)})
    lines, depends = mod.verdict_table(rows)
    r_eff = next(line for line in lines if line.startswith("| R_eff | Ta |"))
    cells = [c.strip() for c in r_eff.strip("|").split("|")]
    assert cells[2:2 + len(names)] == ["ties / ties" if n == "blooming_0" else "wins / wins"
                                       for n in names]
    assert cells[-1] == "depends: blooming_0"
    rmse = next(line for line in lines if line.startswith("| truth_rmse_mm | Ta |"))
    assert rmse.endswith("| holds |") and "ties / ties" in rmse
    assert depends == ["R_eff against Ta: blooming_0"]
    said = mod.reading(rows)
    # 2 parts x every rival x 3 metrics; only R_eff against Ta moves, from a win to a tie
    from stripescan.experiments.study import known_labels

    cells = 2 * (len(known_labels()) - 1) * 3
    assert any(line.startswith(f"- `blooming_0` (blooming 0): keeps {cells - 2} of {cells} "
                               "verdicts of the default; 0 turn") for line in said)
    assert any(line.startswith(f"- `blur_1.5` (lens blur 1.5 px): keeps {cells} of {cells}")
               for line in said)
    assert "- on truth_rmse_mm, the linear iteration against `Ta`: ties on aluminum_stamped; " \
           "ties on pink_concave." in said


def test_results_says_where_asw_control_wins_ties_and_loses_against_each_rival() -> None:
    """examples/results.py's sentences on synthetic rows: the linear iteration's R_eff is
    0.05 above intensity's on every part; its truth RMSE 2 µm worse on aluminum_stamped
    only (scatter 0.2 µm), the same elsewhere."""
    import importlib.util

    script = next(p for p in EXAMPLES if p.stem == "results")
    spec = importlib.util.spec_from_file_location("results", script)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    rows = []
    for part in mod.PARTS:
        for seed in range(5):
            wobble = 0.0002 * ((seed * 3) % 5 - 2)
            for label in ("adaptive", "adaptive_secant", "intensity"):
                asw = label != "intensity"
                worse = 0.002 if asw and part == "aluminum_stamped" else 0.0
                rows.append({"part": part, "variant": "default", "label": label, "seed": seed,
                             "R_eff": 0.6 + (0.05 if asw else 0.0) + wobble * (1 + asw),
                             "truth_rmse_mm": 0.010 + worse + wobble * (2 - asw)})
    verdicts = mod.rival_verdicts(rows)
    word, diff = verdicts[("adaptive", "intensity", "R_eff", "pink_concave")]
    assert word == "wins" and abs(diff - 0.05) < 0.002
    assert verdicts[("adaptive", "intensity", "truth_rmse_mm", "aluminum_stamped")][0] == "loses"
    assert verdicts[("adaptive", "intensity", "truth_rmse_mm", "mickey_mouse")][0] == "ties"
    sentence = next(s for s in mod.rival_sentences(verdicts) if "intensity" in s)
    linear = sentence.split(". And ")[0]
    assert "wins on R_eff on all four parts" in linear
    assert "loses on truth RMSE on aluminum_stamped" in linear
    assert "ties on truth RMSE on mickey_mouse, brown_convex, pink_concave" in linear


def test_the_exposure_study_section_says_what_its_rows_say(tmp_path: Path) -> None:
    """examples/exposure_study.py on synthetic study rows (3 seeds): clip_share 6.0 um
    on every part, intensity 6.5 (worse by 0.5 um, every seed), best_fixed and
    multi_exposure 7.0, the oracle 6.1; the acceptance lines count what the numbers
    say, and the section replaces an older one in place."""
    import importlib.util
    import json

    from stripescan.experiments.summary import write_csv

    script = next(p for p in EXAMPLES if p.stem == "exposure_study")
    spec = importlib.util.spec_from_file_location("exposure_study", script)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    rmse = {"clip_share": 6.0, "intensity": 6.5, "best_fixed": 7.0, "multi_exposure": 7.0,
            "fixed_oracle": 6.1}
    ppf = {"clip_share": 900.0, "intensity": 850.0, "best_fixed": 800.0,
           "multi_exposure": 400.0, "fixed_oracle": 820.0}
    rows = []
    for part in mod.PARTS:
        for label, um in rmse.items():
            for seed in range(3):
                jitter = 0.01 * seed
                row = {"part": part, "variant": "default", "label": label, "seed": seed,
                       "truth_rmse_mm": (um + jitter) / 1000, "points_per_frame": ppf[label] + seed,
                       "coverage": 0.95, "saturated_share": 0.1}
                if label != "clip_share":
                    row.update(matched_rmse_mm=(um + jitter) / 1000,
                               matched_reference_rmse_mm=(6.0 + jitter) / 1000)
                rows.append(row)
    study = tmp_path / "study"
    study.mkdir()
    write_csv(rows, study / "study.csv")
    (study / "study.json").write_text(json.dumps({"spec": {"seeds": [0, 1, 2],
                                                           "base": {"step_mm": None}}}))
    results = tmp_path / "results.md"
    results.write_text(f"# Results\n\nintro\n\n{mod.HEADING}\n\nold text\n\n## Later\n\nkept\n")
    out = subprocess.run([sys.executable, str(script), "--study", str(study), "--results",
                          str(results)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    text = results.read_text()
    assert "old text" not in text and text.endswith("## Later\n\nkept\n")
    assert "| intensity | 6.51 ± 0.02 | +0.50 [+0.50, +0.50] worse |" in text
    assert ("- clip_share better than intensity, best_fixed, multi_exposure on truth_rmse_mm "
            "on 4 of 4 parts") in text
    assert "on matched_rmse_mm on 4 of 4 parts" in text
    assert "- points per captured frame above intensity and multi_exposure on 4 of 4" in text
    # with ceilings: a part where intensity takes every visible column is said so, and the
    # section can be written against another reference
    by = {(r.part, r.label, r.metric): r for r in mod.summarize(rows, reference="intensity",
                                                               metrics=mod.METRICS)}
    lines = mod.acceptance(by, "intensity", {"mickey_mouse": 851.2, "brown_convex": 900.0})
    ppf_line = next(line for line in lines if line.startswith("- points per captured"))
    assert "on mickey_mouse 851.0 of 851.2" in ppf_line and "brown_convex" not in ppf_line
    other = mod.section(rows, {"seeds": [0, 1, 2]}, "intensity", {"mickey_mouse": 851.2})
    assert "| ceiling (visible columns) | - | - | - | 851.2 |" in other
    assert "| run | truth RMSE (µm) | - intensity (µm), 95 % CI |" in other
    assert "- mickey_mouse: clip_share 6.01 µm, fixed_oracle 6.11 µm (-0.10 µm" in text


def test_results_merges_studies_and_refuses_one_scan_with_two_figures(tmp_path: Path) -> None:
    """examples/results.py --rows: two study.csv files that both hold (p, default, a, 0)
    with the same figures give it once beside each file's own rows; a third holding it
    with another truth RMSE is refused, naming the scan and the metric."""
    import importlib.util

    script = next(p for p in EXAMPLES if p.stem == "results")
    spec = importlib.util.spec_from_file_location("results", script)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    head = "part,variant,label,seed,points,truth_rmse_mm,frames\n"
    one, two, bad = tmp_path / "one.csv", tmp_path / "two.csv", tmp_path / "bad.csv"
    one.write_text(head + "p,default,a,0,100,0.01,10\np,default,b,0,90,0.02,10\n")
    two.write_text(head + "p,default,a,0,100,0.01,10\np,default,c,0,80,0.03,10\n")
    bad.write_text(head + "p,default,a,0,100,0.011,10\n")
    rows = mod.merged_rows([one, two])
    assert sorted(r["label"] for r in rows) == ["a", "b", "c"]
    with pytest.raises(ValueError, match=r"'a', '0'\): truth_rmse_mm differs"):
        mod.merged_rows([one, bad])


def test_part_accuracy_gives_each_labels_deviation_from_the_nominals(tmp_path: Path) -> None:
    """examples/part_accuracy.py on a hand-made study: label a is 1, 3 and 2 um above a
    1 mm nominal (mean 2, t(0.975, 2) 4.303 * 1 / sqrt(3) = 2.48), label b 20 um above,
    no value, then on it (mean 10, t(0.975, 1) 12.706 * 14.14 / sqrt(2) = 127.1): in a
    +-10 um tolerance 3 of 3 and 1 of 3."""
    import importlib.util
    import json

    script = next(p for p in EXAMPLES if p.stem == "part_accuracy")
    spec = importlib.util.spec_from_file_location("part_accuracy", script)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    jobs = tmp_path / "jobs"
    jobs.mkdir()
    (jobs / "p.json").write_text(json.dumps({"name": "j", "part": "p", "tools": [
        {"name": "t", "type": "step", "nominal": {"step_mm": 1.0},
         "tolerance": {"step_mm": [-0.01, 0.01]}}]}))
    study = tmp_path / "study"
    study.mkdir()
    rows = [("a", "1.001"), ("a", "1.003"), ("a", "1.002"), ("b", "1.02"), ("b", ""),
            ("b", "1.0")]
    (study / "repeatability.csv").write_text(
        "variant,part,label,seed,ok,error,t.step_mm\n"
        + "".join(f"default,p,{lb},{i},,,{v}\n" for i, (lb, v) in enumerate(rows)))
    text = mod.main(study, jobs)
    assert "| t.step_mm | 1 | +2.0 ± 2.5, 3/3 | +10.0 ± 127.1, 1/3 |" in text
