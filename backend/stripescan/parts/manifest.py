"""Part manifests: one TOML file per part, geometry + material + size + scan range.

Format (``sample_parts/*.toml``; see docs/parts.md)::

    name = "plate_matt_ceramic"          # required, [a-z0-9_]+
    description = "..."                 # optional
    size_mm = [90.0, 70.0]              # footprint: x along the laser line, y the scan direction
    [geometry]
    kind = "analytic"                   # analytic | heightmap | mesh
    recipe = "plate"                    # analytic: a name in stripescan.parts.shapes.RECIPES
    params = { thickness_mm = 3.0 }     # analytic: keyword arguments of the recipe
    # heightmap: file = "x.png", cell_mm = 0.25, height_mm = 10.0, base_mm = 2.0
    #            mesh = "x.stl" (optional: the STL it was rasterised from, in the part's
    #            frame: it can then turn on the simulated turntable)
    # mesh:      file = "x.stl", cell_mm = 0.2, scale = 1.0
    [material]
    preset = "matt_ceramic"             # and/or explicit fields of Material
    [scan]
    start_mm = 5.0                       # stage positions (part y under the laser), mm
    stop_mm = 65.0
    step_mm = 0.2
    [turntable]                          # optional, mesh parts only: scanned on a turntable
    step_deg = 1.8                       # plate angle between profiles, deg
    range_deg = 360.0                    # the turn a scan covers, deg
    axis_mm = [0.0, 35.0]                # the turntable's axis, mesh (x, y), mm (default:
                                         # the footprint's centre); the mesh's z = 0 on the plate

The footprint is x in [-size_x/2, size_x/2], y in [0, size_y]; off the footprint
there is no surface (the stage top is a black absorber).
"""

from __future__ import annotations

import inspect
import re
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from stripescan import resources
from stripescan.parts.heightfield import grid_from_image, grid_from_mesh
from stripescan.parts.material import Material, material_from_spec
from stripescan.parts.shapes import RECIPES

Array = npt.NDArray[np.float64]
GeometryKind = Literal["analytic", "heightmap", "mesh"]
PartDirs = Path | Sequence[Path] | None
"""Where named parts are looked up: one directory, several (the first holding a name
wins: the workstation's parts, then the operator's own), or None (the sample parts)."""

SAMPLE_PARTS_DIR = resources.parts_dir()
"""The sample parts shipped with the package: the default ``parts_dir``."""
_NAME_RE = re.compile(r"^[a-z0-9_]{1,64}$")


@dataclass(frozen=True)
class TurntableSpec:
    """How a mesh part is scanned on a turntable (the manifest's ``[turntable]``).

    Attributes:
        step_deg: plate angle between profiles, deg.
        range_deg: the turn a scan covers, deg (a full turn by default).
        axis_mm: the turntable's axis in the mesh's (x, y), mm (after ``scale``); the
            mesh's z = 0 stands on the plate.
    """

    step_deg: float = 1.8
    range_deg: float = 360.0
    axis_mm: tuple[float, float] = (0.0, 0.0)


class PartError(ValueError):
    """A part manifest is wrong; the message names the file and the field."""


@dataclass(frozen=True)
class Part:
    """A part on the stage: its top surface z = height(x, y) and its material.

    Attributes:
        name: identifier (file stem of the manifest).
        description: text for people.
        size_mm: (x, y) footprint size, mm.
        kind: how the geometry was given.
        material: the surface material.
        scan_range_mm: (start, stop) stage positions of a full scan, mm.
        step_mm: default profile spacing of a scan, mm.
        source: path of the manifest.
        mesh_path: the mesh file of a ``mesh`` part (None for the other kinds).
        mesh_scale: the manifest's ``scale`` of the mesh's coordinates (to mm).
        turntable: how it is scanned on a turntable (None: not a turntable part; a
            linear scan of a turntable part is ``dataclasses.replace(part, turntable=None)``).
    """

    name: str
    description: str
    size_mm: tuple[float, float]
    kind: GeometryKind
    material: Material
    scan_range_mm: tuple[float, float]
    step_mm: float
    source: Path | None = None
    _surface: Any = field(default=None, repr=False, compare=False)
    z_max_mm: float = 0.0
    mesh_path: Path | None = None
    mesh_scale: float = 1.0
    turntable: TurntableSpec | None = None

    def height(self, x: npt.ArrayLike, y: npt.ArrayLike) -> Array:
        """Top surface height (mm) at part coordinates, NaN off the footprint."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        z = np.asarray(self._surface(x, y), dtype=np.float64)
        on = (np.abs(x) <= self.size_mm[0] / 2) & (y >= 0) & (y <= self.size_mm[1])
        return np.where(on, z, np.nan)

    def normal(self, x: npt.ArrayLike, y: npt.ArrayLike, eps_mm: float = 0.02) -> Array:
        """Unit upward surface normal (..., 3) by central differences."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        dzdx = (self.height(x + eps_mm, y) - self.height(x - eps_mm, y)) / (2 * eps_mm)
        dzdy = (self.height(x, y + eps_mm) - self.height(x, y - eps_mm)) / (2 * eps_mm)
        # At the footprint's edge one side is NaN: fall back to one-sided differences.
        z0 = self.height(x, y)
        dzdx = np.where(np.isnan(dzdx), (self.height(x + eps_mm, y) - z0) / eps_mm, dzdx)
        dzdx = np.where(np.isnan(dzdx), (z0 - self.height(x - eps_mm, y)) / eps_mm, dzdx)
        dzdy = np.where(np.isnan(dzdy), (self.height(x, y + eps_mm) - z0) / eps_mm, dzdy)
        dzdy = np.where(np.isnan(dzdy), (z0 - self.height(x, y - eps_mm)) / eps_mm, dzdy)
        n = np.stack([-dzdx, -dzdy, np.ones_like(dzdx)], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def summary(self) -> dict[str, Any]:
        """A JSON-ready description (what `stripescan parts` and the API list)."""
        return {
            "name": self.name,
            "description": self.description,
            "kind": self.kind,
            "size_mm": list(self.size_mm),
            "height_mm": round(self.z_max_mm, 3),
            "material": self.material.name,
            "scan_range_mm": list(self.scan_range_mm),
            "step_mm": self.step_mm,
            "mesh": self.mesh_path is not None,
            "turntable": (None if self.turntable is None else
                          {"step_deg": self.turntable.step_deg,
                           "range_deg": self.turntable.range_deg,
                           "axis_mm": list(self.turntable.axis_mm)}),
        }


def _need(table: dict[str, Any], key: str, where: str, kind: type | tuple[type, ...]) -> Any:
    if key not in table:
        raise PartError(f"{where}.{key}: required field is missing")
    value = table[key]
    if not isinstance(value, kind) or isinstance(value, bool):
        names = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
        raise PartError(f"{where}.{key}: must be {names}, got {value!r}")
    return value


def _pair(table: dict[str, Any], key: str, where: str) -> tuple[float, float]:
    value = _need(table, key, where, list)
    if len(value) != 2 or not all(isinstance(v, int | float) for v in value):
        raise PartError(f"{where}.{key}: must be a list of two numbers, got {value!r}")
    return float(value[0]), float(value[1])


def parse_manifest(data: dict[str, Any], *, base_dir: Path, source: Path | None = None) -> Part:
    """Validate a manifest (already parsed TOML) and build the part.

    Raises:
        PartError: naming the first wrong field.
    """
    known_top = {"name", "description", "size_mm", "geometry", "material", "scan", "paper",
                 "turntable"}
    for key in data:
        if key not in known_top:
            raise PartError(f"{key}: unknown field (known: {', '.join(sorted(known_top))})")
    name = _need(data, "name", "part", str)
    if not _NAME_RE.match(name):
        raise PartError(f"name: must match [a-z0-9_]{{1,64}}, got {name!r}")
    description = str(data.get("description", ""))
    sx, sy = _pair(data, "size_mm", "part")
    if not (1.0 <= sx <= 500.0 and 1.0 <= sy <= 2000.0):
        raise PartError(f"size_mm: must be within [1, 500] x [1, 2000] mm, got {[sx, sy]}")
    geo = _need(data, "geometry", "part", dict)
    kind = _need(geo, "kind", "geometry", str)
    surface = _surface(geo, kind, base_dir, (sx, sy))
    material = _material(_need(data, "material", "part", dict))
    start, stop, step = _scan_range(_need(data, "scan", "part", dict), sy)
    z_max = _check_heights(surface, (sx, sy))
    mesh = _mesh_file(geo, kind, base_dir)
    return Part(
        name=name, description=description, size_mm=(sx, sy),
        kind=kind,  # type: ignore[arg-type]
        material=material, scan_range_mm=(start, stop), step_mm=step, source=source,
        _surface=surface, z_max_mm=z_max, mesh_path=mesh,
        mesh_scale=float(geo.get("scale", 1.0)),
        turntable=_turntable(data.get("turntable"), kind, (sx, sy)),
    )


def _mesh_file(geo: dict[str, Any], kind: str, base_dir: Path) -> Path | None:
    """The part's mesh: a mesh part's ``file``, or a height map's ``mesh`` (the STL an
    own part was rasterised from, kept so that it can turn on the turntable)."""
    if kind == "mesh":
        return (base_dir / geo["file"]).resolve()
    if "mesh" not in geo:
        return None
    path = (base_dir / _need(geo, "mesh", "geometry", str)).resolve()
    if not path.is_file():
        raise PartError(f"geometry.mesh: no such file {path.name!r}")
    return path


def _turntable(table: Any, kind: str, size_mm: tuple[float, float]) -> TurntableSpec | None:
    """The manifest's optional ``turntable`` table."""
    if table is None:
        return None
    if not isinstance(table, dict):
        raise PartError("turntable: must be a table")
    if kind != "mesh":
        raise PartError(f"turntable: only a mesh part can be scanned on a turntable, this "
                        f"one is {kind}")
    for key in table:
        if key not in ("step_deg", "range_deg", "axis_mm"):
            raise PartError(f"turntable.{key}: unknown field (known: axis_mm, range_deg, "
                            f"step_deg)")
    step = float(table.get("step_deg", 1.8))
    turn = float(table.get("range_deg", 360.0))
    if not 0.01 <= step <= 90.0:
        raise PartError(f"turntable.step_deg: must be within [0.01, 90] deg, got {step}")
    if not step <= turn <= 360.0:
        raise PartError(f"turntable.range_deg: must be within [step_deg, 360] deg, got {turn}")
    axis = (_pair(table, "axis_mm", "turntable") if "axis_mm" in table
            else (0.0, size_mm[1] / 2))
    return TurntableSpec(step_deg=step, range_deg=turn, axis_mm=axis)


def _surface(geo: dict[str, Any], kind: str, base_dir: Path, size_mm: tuple[float, float]) -> Any:
    """The height function h(x, y) of the manifest's ``geometry`` table."""
    if kind == "analytic":
        return _analytic_surface(geo)
    if kind in ("heightmap", "mesh"):
        return _file_surface(geo, kind, base_dir, size_mm)
    raise PartError(f"geometry.kind: must be analytic, heightmap or mesh, got {kind!r}")


def _analytic_surface(geo: dict[str, Any]) -> Any:
    """An analytic recipe with its checked parameters."""
    recipe_name = _need(geo, "recipe", "geometry", str)
    if recipe_name not in RECIPES:
        raise PartError(
            f"geometry.recipe: unknown recipe {recipe_name!r} (known: {', '.join(sorted(RECIPES))})"
        )
    recipe = RECIPES[recipe_name]
    params = geo.get("params", {})
    if not isinstance(params, dict):
        raise PartError("geometry.params: must be a table")
    accepted = set(inspect.signature(recipe).parameters) - {"x", "y"}
    for key, value in params.items():
        if key not in accepted:
            raise PartError(
                f"geometry.params.{key}: not a parameter of {recipe_name} "
                f"(known: {', '.join(sorted(accepted))})"
            )
        if not isinstance(value, int | float) or isinstance(value, bool):
            raise PartError(f"geometry.params.{key}: must be a number, got {value!r}")
    fixed = {k: float(v) for k, v in params.items()}

    def surface(x: Array, y: Array, _r: Any = recipe, _p: dict[str, float] = fixed) -> Array:
        return np.asarray(_r(x, y, **_p), dtype=np.float64)

    return surface


def _file_surface(geo: dict[str, Any], kind: str, base_dir: Path,
                  size_mm: tuple[float, float]) -> Any:
    """A height map image or a mesh beside the manifest, rasterised on its grid."""
    sx, sy = size_mm
    file_name = _need(geo, "file", "geometry", str)
    path = (base_dir / file_name).resolve()
    if not path.is_file():
        raise PartError(f"geometry.file: {file_name} not found beside the manifest")
    cell = float(_need(geo, "cell_mm", "geometry", (int, float)))
    if not 0.01 <= cell <= 5.0:
        raise PartError(f"geometry.cell_mm: must be within [0.01, 5] mm, got {cell}")
    try:
        if kind == "heightmap":
            return grid_from_image(
                path, cell_mm=cell,
                height_mm=float(_need(geo, "height_mm", "geometry", (int, float))),
                base_mm=float(geo.get("base_mm", 0.0)), x0_mm=-sx / 2, y0_mm=0.0)
        return grid_from_mesh(path, cell_mm=cell, x_range=(-sx / 2, sx / 2),
                              y_range=(0.0, sy), scale=float(geo.get("scale", 1.0)))
    except (ValueError, OSError) as exc:
        msg = str(exc)
        raise PartError(msg if msg.startswith("geometry.") else f"geometry.file: {msg}") from exc


def _material(table: dict[str, Any]) -> Any:
    """The manifest's ``material`` table as a Material."""
    try:
        return material_from_spec(table)
    except KeyError as exc:
        raise PartError(f"{exc.args[0]}: unknown material field") from exc
    except (TypeError, ValueError) as exc:
        raise PartError(str(exc)) from exc


def _scan_range(scan: dict[str, Any], length_mm: float) -> tuple[float, float, float]:
    """(start, stop, step) of the manifest's ``scan`` table, mm."""
    start = float(_need(scan, "start_mm", "scan", (int, float)))
    stop = float(_need(scan, "stop_mm", "scan", (int, float)))
    step = float(scan.get("step_mm", 0.2))
    if not 0.0 <= start < stop <= length_mm:
        raise PartError(f"scan.start_mm/stop_mm: need 0 <= start < stop <= size_mm[1], got {start}, {stop}")
    if not 0.005 <= step <= 10.0:
        raise PartError(f"scan.step_mm: must be within [0.005, 10] mm, got {step}")
    return start, stop, step


def _check_heights(surface: Any, size_mm: tuple[float, float]) -> float:
    """The surface's highest point over the footprint, mm, after checking it has one and
    never dips below the stage top."""
    sx, sy = size_mm
    xs, ys = np.meshgrid(np.linspace(-sx / 2, sx / 2, 201), np.linspace(0, sy, 201))
    z = np.asarray(surface(xs, ys), dtype=np.float64)
    if not np.isfinite(z).any():
        raise PartError("geometry: the surface has no finite height over the footprint")
    if np.nanmin(z) < 0:
        raise PartError(f"geometry: the surface dips below the stage top (min z {np.nanmin(z):.3f} mm)")
    return float(np.nanmax(z))


def read_manifest(path: str | Path) -> Part:
    """Load a manifest file; errors name the file and the field."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise PartError(f"{path}: cannot read ({exc.strerror})") from exc
    except UnicodeDecodeError as exc:
        raise PartError(f"{path.name}: not valid TOML (not UTF-8 text: {exc.reason} at byte "
                        f"{exc.start})") from exc
    except tomllib.TOMLDecodeError as exc:
        raise PartError(f"{path.name}: not valid TOML ({exc})") from exc
    try:
        return parse_manifest(data, base_dir=path.parent, source=path)
    except PartError as exc:
        raise PartError(f"{path.name}: {exc}") from exc


def part_dirs(parts_dir: PartDirs = None) -> list[Path]:
    """The directories of :data:`PartDirs`, in lookup order."""
    if parts_dir is None:
        return [SAMPLE_PARTS_DIR]
    if isinstance(parts_dir, Path | str):
        return [Path(parts_dir)]
    return [Path(d) for d in parts_dir]


def list_parts(*, parts_dir: PartDirs = None) -> list[str]:
    """Names of the parts in ``parts_dir`` (the shipped sample parts by default); a
    directory that does not exist holds none."""
    names = {p.stem for d in part_dirs(parts_dir) for p in d.glob("*.toml")}
    return sorted(names)


@lru_cache(maxsize=64)
def _load_cached(path: str, mtime: float) -> Part:
    return read_manifest(path)


def load_part(name_or_path: str | Path, *, parts_dir: PartDirs = None) -> Part:
    """A part by name (``"plate_aluminum"``, a manifest in ``parts_dir``) or manifest path.

    Args:
        name_or_path: a part name, or the path of a ``.toml`` manifest.
        parts_dir: where named parts are looked up (:data:`PartDirs`); the shipped
            sample parts by default.

    Raises:
        PartError: unknown name, unreadable file, or a wrong field (named).
    """
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml" or candidate.is_file():
        path = candidate
    else:
        name = str(name_or_path)
        if not _NAME_RE.match(name):
            raise PartError(f"unknown part {name!r}")
        found = [d / f"{name}.toml" for d in part_dirs(parts_dir)
                 if (d / f"{name}.toml").is_file()]
        if not found:
            known = ", ".join(list_parts(parts_dir=parts_dir))
            raise PartError(f"unknown part {name!r} (known: {known})")
        path = found[0]
    if not path.is_file():
        raise PartError(f"{path}: no such part manifest")
    return _load_cached(str(path.resolve()), path.stat().st_mtime)
