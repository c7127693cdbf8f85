"""Part manifests: every sample loads; errors name the field."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stripescan.parts import PartError, list_parts, load_part, read_manifest

PAPER_PARTS = ["aluminum_stamped", "mickey_mouse", "brown_convex", "pink_concave"]
PLATES = ["plate_aluminum", "plate_pink_resin", "plate_stainless", "plate_black_plastic",
          "plate_matt_ceramic", "plate_brown_resin"]


def test_samples_are_all_there_and_load() -> None:
    names = list_parts()
    for name in PAPER_PARTS + PLATES:
        assert name in names
    kinds = {load_part(n).kind for n in names}
    assert kinds == {"analytic", "heightmap", "mesh"}
    for n in names:
        part = load_part(n)
        lo, hi = part.scan_range_mm
        ys = np.linspace(lo, hi, 5)
        z = part.height(np.zeros(5), ys)
        assert np.isfinite(z).all() and (z >= 0).all(), n


def test_mesh_part_keeps_its_shape() -> None:
    part = load_part("mickey_mouse")
    # The head's top: sphere centre z = -10, radius 30.
    assert part.height(0.0, 31.0) == pytest.approx(20.0, abs=0.2)
    assert part.height(40.0, 5.0) == pytest.approx(2.0, abs=0.05)


GOOD = """
name = "tmp_part"
size_mm = [50.0, 40.0]
[geometry]
kind = "analytic"
recipe = "plate"
params = { thickness_mm = 3.0 }
[material]
preset = "matt_ceramic"
[scan]
start_mm = 2.0
stop_mm = 30.0
"""


@pytest.mark.parametrize(("old", "new", "field"), [
    ('recipe = "plate"', 'recipe = "plat"', "geometry.recipe"),
    ("thickness_mm = 3.0", "thickness = 3.0", "geometry.params.thickness"),
    ('preset = "matt_ceramic"', 'preset = "unobtainium"', "material.preset"),
    ('preset = "matt_ceramic"', 'preset = "matt_ceramic"\nalbedo = 1.5', "material.albedo"),
    ("stop_mm = 30.0", "stop_mm = 99.0", "scan.start_mm/stop_mm"),
    ("size_mm = [50.0, 40.0]", 'size_mm = "big"', "size_mm"),
    ('kind = "analytic"', 'kind = "cad"', "geometry.kind"),
    ('name = "tmp_part"', 'name = "Tmp Part"', "name"),
])
def test_a_broken_manifest_names_the_field(tmp_path: Path, old: str, new: str, field: str) -> None:
    path = tmp_path / "tmp_part.toml"
    path.write_text(GOOD.replace(old, new))
    with pytest.raises(PartError) as info:
        read_manifest(path)
    message = str(info.value)
    assert message.startswith("tmp_part.toml: ")
    assert field in message


def test_unknown_part_and_bad_toml(tmp_path: Path) -> None:
    with pytest.raises(PartError, match="unknown part 'nope'"):
        load_part("nope")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [")
    with pytest.raises(PartError, match="not valid TOML"):
        read_manifest(bad)
