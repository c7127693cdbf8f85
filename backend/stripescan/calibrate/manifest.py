"""The calibration manifest: which images show the board, the laser and the stage.

```json
{"pattern": {"columns": 11, "rows": 6, "square_mm": 13.0, "board_thickness_mm": 0.0},
 "laser_channel": "red",
 "views": [{"board": "frame0.jpg"},
           {"board": "p3.png", "laser": "l3.png", "laser_off": "b3.png",
            "stage_mm": 12.0, "reference": false, "placement": "A"}]}
```

Paths are relative to the manifest's folder. ``columns`` x ``rows`` are inner corners.

A turntable calibration (docs/calibration.md "The turntable's axis") gives the plate's
angle of each view of the board standing on the plate, ``"turntable_deg"`` (degrees,
growing as the plate turns clockwise seen from above), and the board origin's height
above the plate: ``"turntable": {"board_origin_height_mm": 44.0}`` (default 0). Views of
one ``placement`` show the board standing still on the plate; at least
:data:`MIN_TURNTABLE_VIEWS` turntable views spanning :data:`MIN_TURNTABLE_SPAN_DEG` are
needed.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

MAX_VIEWS = 200
"""Most views a manifest may list. A calibration uses 10 to 40; OpenCV's joint camera
fit solves for six pose parameters a view at once, so its time and memory grow faster
than the views (the red team's 3,000 views of one image reached 18 GB)."""
MAX_IMAGES = 200
"""Most distinct image files a manifest may name (board, laser and laser-off images
together): each is read and searched once; the upload takes at most 200 files too."""
MAX_TOTAL_PIXELS = 400_000_000
"""Most pixels of the distinct images together, from their headers before any is decoded:
200 images of 2 Mpx; the chessboard search takes about 0.1 s a Mpx, so a calibration at
the limit takes about a minute, never hours."""
LaserChannel = Literal["red", "gray"]
LASER_CHANNELS: tuple[LaserChannel, ...] = ("red", "gray")
MIN_TURNTABLE_VIEWS = 3
"""Fewest turntable views (``turntable_deg``) an axis is fitted from."""
MIN_TURNTABLE_SPAN_DEG = 30.0
"""The turntable views' angles must span at least this much (a shorter arc leaves the
axis's position poorly defined)."""
_VIEW_KEYS = frozenset({"board", "laser", "laser_off", "stage_mm", "reference", "placement",
                        "turntable_deg"})
_TURNTABLE_KEYS = frozenset({"board_origin_height_mm"})
_PATTERN_KEYS = frozenset({"columns", "rows", "square_mm", "board_thickness_mm",
                           "board_margin_mm"})
_TOP_KEYS = frozenset({"pattern", "laser_channel", "views", "turntable", "distortion"})
Distortion = Literal["full", "radial"]
DISTORTIONS: tuple[Distortion, ...] = ("full", "radial")


class CalibrationError(ValueError):
    """A calibration that cannot be made; the message says why, in one line."""


@dataclass(frozen=True)
class Pattern:
    """The chessboard: inner corners, square size and thickness (mm), and the white
    paper around its outer squares (mm; None: not given, the laser points must lie on
    the squares)."""

    columns: int
    rows: int
    square_mm: float
    board_thickness_mm: float = 0.0
    board_margin_mm: float | None = None


@dataclass(frozen=True)
class ViewSpec:
    """One view of the manifest, its paths resolved.

    Attributes:
        name: the board image's path as the manifest gives it.
        board: the board image (laser off).
        laser: the laser-on image of the same pose, or None (a board view only).
        laser_off: the laser-off frame subtracted from ``laser``, or None.
        stage_mm: the stage position of the view, mm, or None.
        reference: the board lies flat on the stage (its plane is the stage top).
        placement: views of one placement differ by the stage's motion only.
        turntable_deg: the plate's angle of the view, degrees, or None (not a
            turntable view).
    """

    name: str
    board: Path
    laser: Path | None
    laser_off: Path | None
    stage_mm: float | None
    reference: bool
    placement: str
    turntable_deg: float | None = None


@dataclass(frozen=True)
class TurntableSpec:
    """The manifest's ``turntable`` block.

    Attributes:
        board_origin_height_mm: height of the board's origin (its first inner corner)
            above the plate's top, mm: the turntable frame's origin lies this far below
            it on the axis.
    """

    board_origin_height_mm: float = 0.0


@dataclass(frozen=True)
class Manifest:
    """A parsed calibration manifest.

    Attributes:
        turntable: the turntable block, None when no view has ``turntable_deg``.
        distortion: the lens model fitted: "full" (k1, k2, p1, p2, k3, the default) or
            "radial" (k1, k2 only: a long lens whose tangential and k3 terms the views
            cannot tell from the principal point).
    """

    path: Path
    pattern: Pattern
    laser_channel: LaserChannel
    views: tuple[ViewSpec, ...]
    turntable: TurntableSpec | None = None
    distortion: Distortion = "full"

    @property
    def turntable_views(self) -> list[int]:
        """Indices of the views with a plate angle."""
        return [i for i, v in enumerate(self.views) if v.turntable_deg is not None]


def read_manifest(path: str | Path) -> Manifest:
    """Parse and check a manifest file; every named image must exist.

    Raises:
        CalibrationError: the file is missing, not JSON, or breaks the schema.
    """
    path = Path(path)
    if not path.is_file():
        raise CalibrationError(f"{path}: no such manifest file")
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise CalibrationError(f"{path.name}: cannot read: {exc}") from None
    except json.JSONDecodeError as exc:
        raise CalibrationError(f"{path.name}: not JSON ({exc.msg} at line {exc.lineno})") from None
    try:
        return _manifest(path, data)
    except CalibrationError as exc:
        raise CalibrationError(f"{path.name}: {exc}") from None


def _manifest(path: Path, data: Any) -> Manifest:
    _check_keys("the manifest", data, _TOP_KEYS, required=("pattern", "views"))
    pattern = _pattern(data["pattern"])
    channel = data.get("laser_channel", "red")
    if channel not in LASER_CHANNELS:
        raise CalibrationError(f"laser_channel must be 'red' or 'gray', got {channel!r}")
    views = data["views"]
    if not isinstance(views, list) or not views:
        raise CalibrationError("views must be a non-empty list")
    if len(views) > MAX_VIEWS:
        raise CalibrationError(f"{len(views)} views: at most {MAX_VIEWS} accepted (a "
                               "calibration needs 10 to 40)")
    specs = tuple(_view(path.parent, i, v) for i, v in enumerate(views))
    _check_images(specs)
    references = [s.name for s in specs if s.reference]
    if len(references) > 1:
        raise CalibrationError(f"{len(references)} views say reference: true; at most one may")
    distortion = data.get("distortion", "full")
    if distortion not in DISTORTIONS:
        raise CalibrationError(f"distortion must be 'full' or 'radial', got {distortion!r}")
    return Manifest(path=path, pattern=pattern, laser_channel=channel, views=specs,
                    turntable=_turntable(data.get("turntable"), specs),
                    distortion="radial" if distortion == "radial" else "full")


def _turntable(data: Any, specs: tuple[ViewSpec, ...]) -> TurntableSpec | None:
    """The turntable block, checked against the views' angles (None: no turntable)."""
    angles = [s.turntable_deg for s in specs if s.turntable_deg is not None]
    if data is None and not angles:
        return None
    if data is None:
        data = {}
    _check_keys("turntable", data, _TURNTABLE_KEYS, required=())
    height = _number("turntable.board_origin_height_mm", data.get("board_origin_height_mm", 0.0),
                     minimum=-1e4, strict=False)
    if len(angles) < MIN_TURNTABLE_VIEWS:
        raise CalibrationError(
            f"{len(angles)} view{'s' * (len(angles) != 1)} with turntable_deg; the turntable's "
            f"axis needs at least {MIN_TURNTABLE_VIEWS}")
    span = max(angles) - min(angles)
    if span < MIN_TURNTABLE_SPAN_DEG:
        raise CalibrationError(
            f"the turntable views span {span:g} deg; the axis needs at least "
            f"{MIN_TURNTABLE_SPAN_DEG:g} deg between the first and last plate angle")
    return TurntableSpec(board_origin_height_mm=height)


def _check_images(specs: tuple[ViewSpec, ...]) -> None:
    """The distinct images within :data:`MAX_IMAGES` and :data:`MAX_TOTAL_PIXELS`, from
    their headers (an image whose header is refused is refused, with its message, when
    it is read)."""
    from stripescan.imageio import ImageReadError, image_shape

    images = {p for s in specs for p in (s.board, s.laser, s.laser_off) if p is not None}
    if len(images) > MAX_IMAGES:
        raise CalibrationError(f"the views name {len(images)} distinct images: at most "
                               f"{MAX_IMAGES} accepted")
    total = 0
    for image in sorted(images):
        try:
            rows, cols = image_shape(image)
        except ImageReadError:
            continue
        total += rows * cols
        if total > MAX_TOTAL_PIXELS:
            raise CalibrationError(
                f"the views' {len(images)} distinct images hold more than "
                f"{MAX_TOTAL_PIXELS // 1_000_000} Mpx together: at most that is accepted")


def _check_keys(where: str, data: Any, allowed: frozenset[str], *, required: tuple[str, ...]
                ) -> None:
    if not isinstance(data, dict):
        raise CalibrationError(f"{where} must be a JSON object")
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise CalibrationError(f"{where}: unknown field {unknown[0]!r}")
    for key in required:
        if key not in data:
            raise CalibrationError(f"{where}: missing field {key!r}")


def _number(where: str, value: Any, *, minimum: float, strict: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise CalibrationError(f"{where} must be a number, got {value!r}")
    if value < minimum or (strict and value == minimum) or value != value:
        raise CalibrationError(f"{where} must be {'>' if strict else '>='} {minimum:g}, "
                               f"got {value!r}")
    return float(value)


def _pattern(data: Any) -> Pattern:
    _check_keys("pattern", data, _PATTERN_KEYS, required=("columns", "rows", "square_mm"))
    sides = []
    for key in ("columns", "rows"):
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, int) or not 2 <= value <= 100:
            raise CalibrationError(f"pattern.{key} must be an integer 2..100, got {value!r}")
        sides.append(value)
    square = _number("pattern.square_mm", data["square_mm"], minimum=0.0, strict=True)
    margin = data.get("board_margin_mm")
    if margin is not None and _number("pattern.board_margin_mm", margin, minimum=0.0,
                                      strict=False) > 10 * square:
        raise CalibrationError(f"pattern.board_margin_mm must be at most 10 squares "
                               f"({10 * square:g} mm), got {margin!r}")
    return Pattern(
        columns=sides[0], rows=sides[1], square_mm=square,
        board_thickness_mm=_number("pattern.board_thickness_mm",
                                   data.get("board_thickness_mm", 0.0), minimum=0.0, strict=False),
        board_margin_mm=None if margin is None else float(margin),
    )


def _image(folder: Path, where: str, value: Any) -> Path:
    if not isinstance(value, str) or not value:
        raise CalibrationError(f"{where} must be a file name, got {value!r}")
    file = folder / value
    if not file.is_file():
        raise CalibrationError(f"{where}: {value}: no such file")
    return file


def _view(folder: Path, i: int, data: Any) -> ViewSpec:
    where = f"views[{i}]"
    _check_keys(where, data, _VIEW_KEYS, required=("board",))
    laser = data.get("laser")
    laser_off = data.get("laser_off")
    if laser is None and laser_off is not None:
        raise CalibrationError(f"{where}: laser_off without laser")
    stage = data.get("stage_mm")
    reference = data.get("reference", False)
    if not isinstance(reference, bool):
        raise CalibrationError(f"{where}.reference must be true or false, got {reference!r}")
    if reference and laser is None:
        raise CalibrationError(f"{where}: a reference view needs a laser image")
    turntable = data.get("turntable_deg")
    if turntable is not None:
        turntable = _number(f"{where}.turntable_deg", turntable, minimum=-1e4, strict=False)
        if turntable > 1e4:
            raise CalibrationError(f"{where}.turntable_deg must be <= 10000, got {turntable!r}")
        if stage is not None:
            raise CalibrationError(f"{where}: stage_mm and turntable_deg together; a view is "
                                   "on the linear stage or on the turntable")
    placement = data.get("placement", "stage")
    if not isinstance(placement, str) or not placement:
        raise CalibrationError(f"{where}.placement must be a non-empty string")
    return ViewSpec(
        name=str(data["board"]) if isinstance(data["board"], str) else "",
        board=_image(folder, f"{where}.board", data["board"]),
        laser=None if laser is None else _image(folder, f"{where}.laser", laser),
        laser_off=None if laser_off is None else _image(folder, f"{where}.laser_off", laser_off),
        stage_mm=None if stage is None else _number(f"{where}.stage_mm", stage,
                                                    minimum=-1e6, strict=False),
        reference=reference,
        placement=placement,
        turntable_deg=turntable,
    )
