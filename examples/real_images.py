"""Stripe width and centres on real camera frames (not made by our simulator).

For each real frame: effective columns, the columns whose GF width is within
theta_w = 25 px, the mean width of those by GF and by the BPNN, the ASW of
all columns by both, and the number of gray gravity centres; then the sensor
profile measured from each camera's frames (docs/sensor_profile.md) and how many
lit columns give centres with the paper's thresholds and with the profile's (also
over the 101 frames of ``--turntable`` when that folder exists); overlays of the
centres on two of the frames. Writes ``docs/real_images.md`` and
``docs/real_overlay_*.png``.

Run: ``.venv/bin/python examples/real_images.py [--images DIR] [--turntable DIR]
[--out DIR]`` (``--images`` defaults to ``../shared/real_stripes`` when it exists,
else the test copies in ``tests/data/real_stripes``; ``--turntable DIR`` adds the
turntable recording's line, e.g. ``../shared/real_turntable/frames_1_1``, about 1 min).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from stripescan.commands.centers import draw_centers
from stripescan.geometry import SensorProfile
from stripescan.imageio import read_stripe_image
from stripescan.scan.sensorprofile import profile_from_frames
from stripescan.stripe import THETA_G, THETA_W_PX, extract_centers, measure_asw

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "real_stripes"
TEST_COPIES = ROOT / "tests" / "data" / "real_stripes"
TURNTABLE = ROOT.parent / "shared" / "real_turntable" / "frames_1_1"


def camera_of(label: str) -> str:
    """Which camera (and reading) a frame belongs to: one profile each."""
    return label.split(".")[0].rsplit("_", 1)[0] if label.startswith("fabscan") else label


def coverage(image: np.ndarray, theta_g: float, theta_w: float) -> tuple[int, int]:
    """(lit columns, lit columns with a centre): lit measured apart from the stripe
    code, the column's maximum at least theta_g above its median."""
    lit = np.flatnonzero(image.max(axis=0).astype(float) - np.median(image, axis=0) >= theta_g)
    centres = extract_centers(image, theta_g=theta_g, theta_w=theta_w)
    return int(lit.size), int(np.isin(lit, centres.columns).sum())


def coverage_row(label: str, image: np.ndarray, profile: SensorProfile) -> str:
    lit0, kept0 = coverage(image, THETA_G, THETA_W_PX)
    lit1, kept1 = coverage(image, profile.theta_g_dn, profile.theta_w_px)
    return (f"| {label} | {lit0} | {kept0} ({100 * kept0 / max(lit0, 1):.0f}%) | {lit1} | "
            f"{kept1} ({100 * kept1 / max(lit1, 1):.0f}%) |")


def profile_row(camera: str, frames: int, p: SensorProfile) -> str:
    w5, w50, w95 = p.widths_px
    return (f"| {camera} | {frames} | {p.dark_dn:g} / {p.noise_dn:g} | {p.theta_g_dn:g} | "
            f"{w5:g} / {w50:g} / {w95:g} | {p.theta_w_px:g} | {p.width_window_px} | "
            f"{p.favourite_px:g} ({p.band_px[0]:g}-{p.band_px[1]:g}) |")


def turntable_summary(folder: Path) -> str:
    """One line on the whole turntable recording: the share of lit columns with a
    centre per frame (min / median / max), paper's thresholds against the profile's."""
    files = sorted(folder.glob("*.jpg"))
    if not files:
        return ""
    images = [read_stripe_image(f) for f in files]
    p = profile_from_frames(images, channel="red", source=f"{len(files)} frames")
    before = [k / max(n, 1) for n, k in (coverage(i, THETA_G, THETA_W_PX) for i in images)]
    after = [k / max(n, 1) for n, k in (coverage(i, p.theta_g_dn, p.theta_w_px) for i in images)]

    def spread(v: list[float]) -> str:
        return " / ".join(f"{100 * x:.0f}%" for x in (min(v), float(np.median(v)), max(v)))

    return (f"Over all {len(files)} frames of the FabScanPi turntable recording "
            f"(`../shared/real_turntable/frames_1_1`, one profile from all of them: theta_g "
            f"{p.theta_g_dn:g} DN, theta_w {p.theta_w_px:g} px), the share of lit columns "
            f"with a centre per frame (min / median / max): {spread(before)} with the "
            f"paper's thresholds, {spread(after)} with the profile's.\n")


def frames(folder: Path) -> list[tuple[str, Path, dict]]:
    """(label, file, read options) of the real frames found in ``folder``."""
    out: list[tuple[str, Path, dict]] = []
    for path in sorted(folder.glob("fabscan_*.jpg")):
        out.append((path.name, path, {}))
    laser, background = folder / "3dss_laser.png", folder / "3dss_laser_background.png"
    if laser.is_file() and background.is_file():
        out.append(("3dss_laser.png, laser-off frame subtracted", laser,
                    {"vertical": True, "background": background}))
        out.append(("3dss_laser.png, raw (room light)", laser, {"vertical": True}))
    return out


def overlay(image: np.ndarray, wide: tuple, kept: tuple, path: Path) -> None:
    """Half-size gray picture of ``image``: (rows, cols) centres of columns wider
    than theta_w in red, the centres the workstation keeps in green."""
    small = cv2.resize(image, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA)
    picture = draw_centers(small, wide[0] * 0.5, wide[1] * 0.5, color_bgr=(0, 0, 255))
    cv2.imwrite(str(path), draw_centers(picture, kept[0] * 0.5, kept[1] * 0.5))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", type=Path,
                        default=SHARED if SHARED.is_dir() else TEST_COPIES)
    parser.add_argument("--turntable", type=Path, default=None,
                        help=f"also the whole turntable recording (e.g. {TURNTABLE})")
    parser.add_argument("--out", type=Path, default=ROOT / "docs")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    lines = []
    pictures = []
    read = [(label, path, options, read_stripe_image(path, **options))
            for label, path, options in frames(args.images)]
    cameras: dict[str, list[np.ndarray]] = {}
    for label, _, _, image in read:
        cameras.setdefault(camera_of(label), []).append(image)
    profiles = {c: profile_from_frames(imgs, channel="red") for c, imgs in cameras.items()}
    profile_lines = [profile_row(c, len(cameras[c]), p) for c, p in profiles.items()]
    cover_lines = [coverage_row(label, image, profiles[camera_of(label)])
                   for label, _, _, image in read]
    turntable = turntable_summary(args.turntable) if args.turntable is not None else ""
    for label, path, options, image in read:
        gf = measure_asw(image, method="gf")
        nn = measure_asw(image, method="bpnn")
        within = gf.widths <= THETA_W_PX
        gf_in = float(gf.widths[within].mean()) if within.any() else float("nan")
        nn_in = float(nn.widths[within].mean()) if within.any() else float("nan")
        centers = extract_centers(image)
        every = extract_centers(image, theta_w=np.inf)
        lines.append(
            f"| {label} | {gf.effective_columns} | {int(within.sum())} | {gf_in:.2f} | "
            f"{nn_in:.2f} | {(nn_in - gf_in) / gf_in * 100:+.1f}% | {gf.asw:.2f} | "
            f"{nn.asw:.2f} | {centers.count} |"
        )
        name = None
        kept = (centers.rows, centers.columns.astype(float))
        wide = (every.rows, every.columns.astype(float))
        if path.name == "fabscan_1_1_050.jpg":
            name = "real_overlay_fabscan.png"
            overlay(image, wide, kept, args.out / name)
        elif options.get("background") is not None:
            name = "real_overlay_3dss.png"
            # back to the file's orientation: the stripe runs down the rows
            overlay(np.ascontiguousarray(image.T), wide[::-1], kept[::-1], args.out / name)
        if name:
            pictures.append(f"![{label}]({name})")
    table = "\n".join(lines)
    profile_table = "\n".join(profile_lines)
    cover_table = "\n".join(cover_lines)
    source = args.images.relative_to(ROOT.parent) if args.images.is_relative_to(ROOT.parent) \
        else args.images
    (args.out / "real_images.md").write_text(f"""# Real stripe frames

Generated by `.venv/bin/python examples/real_images.py` from `{source}`
{"" if args.turntable is None else "(and `--turntable ../shared/real_turntable/frames_1_1`)"}
(see its README: FabScanPi frames, GPL-2.0; 3DScanScience frames, CC BY-SA
4.0). The red channel is read; the 3DScanScience stripe is vertical
(`--vertical`) and its laser-off frame is subtracted (`--background`).

"within theta_w": the columns whose GF width is at most theta_w = 25 px, the
only ones that give centre points. Widths in px.

| frame | effective columns | within theta_w | GF mean there | BPNN mean there | BPNN - GF | ASW GF, all | ASW BPNN, all | centres |
| --- | --- | --- | --- | --- | --- | --- | --- | --- |
{table}

## With a measured sensor profile

The paper's theta_g = 70 DN and theta_w = 25 px are its camera's (and the simulated
sensor's). `stripescan profile --images ...` measures a camera's own from its frames
([sensor_profile.md](sensor_profile.md): theta_g from the dark level and noise floor, theta_w from
the GF widths on a window wide enough for the whole stripe). One profile per camera
(and per reading of its frames), from the frames below; widths in px, GF 6 sigma:

| camera | frames | dark / noise (DN) | theta_g (DN) | widths 5th / 50th / 95th | theta_w | width window | favourite (band) |
| --- | --- | --- | --- | --- | --- | --- | --- |
{profile_table}

"lit": columns whose maximum stands at least theta_g above their median (counted
apart from the stripe code); "with a centre": those of them that
`stripe.extract_centers` gives a centre for, at the paper's thresholds (70 DN, 25 px)
and at the profile's:

| frame | lit (70 DN) | with a centre (70 DN, 25 px) | lit (profile) | with a centre (profile) |
| --- | --- | --- | --- | --- |
{cover_table}

{turntable}
The profile's theta_w lies past the BPNN's 31-px window, whose width C_v tops out
near 30 px: every effective column of such a frame passes the width test (a lit
column is an effective one, so every lit column gives a gray gravity centre), and
theta_w says only that this camera's normal stripes are that wide. On the raw 3dss
frame (room light) the noise term decides theta_g (dark 79 DN + 6 x 26 DN): no
column stands clear of the lit room; subtract a laser-off frame. Its favourite
width (the paper's criterion: the brightest unsaturated profiles) is far past the
paper's 10 px too: these frames are over-exposed for the workstation's band, and an
exposure-controlled scan would shorten the exposure (the exposure-control issue).

## The paper's thresholds on these frames

What this shows:

- These real stripes are wide: most columns' GF width is above 25 px (a glow
  and, on the bust, subsurface scattering in plaster), so with the paper's theta_w
  most columns give no centre. The profile measured from the frames (above) lets
  nearly all of them give one; a workstation with exposure control would also
  shorten the exposure of such a camera.
- On the columns within theta_w the BPNN follows GF within 2% on every
  FabScan frame and within about 3% on the plaster bust. The bust's profiles
  sit on a broad pedestal of light scattered through the plaster (8-15% of the
  peak at 3 to 4 sigma, on both sides) that the Gauss-Newton fit folds into
  sigma. A network trained on the simulated and synthetic profiles alone read
  the bust 7% narrower than GF; the training set now includes such glow
  pedestals (`simdata.pedestal_frame`, models/MODEL_CARD.md).
- Over all columns the BPNN's ASW clips near 30 px while GF goes on to 35-57
  px: the network's output range ends at n = 31 px (models/MODEL_CARD.md).
  Both are far beyond the 8-12 px window. The paper's linear iteration then
  steps the exposure down by its recovery factor; our secant controller
  measures such a frame again by GF on a window sized to the stripe
  (`stripescan.stripe.measure_wide_asw`) and steps on that width.
- Raw 3dss (room light, no background subtraction): the column median that GF
  subtracts is not the light around the stripe, and the BPNN, which sees only
  the window, reads the lit surroundings as part of the stripe. Subtract a
  laser-off frame.
- The overlays (half size) show the gray gravity centres: green where the
  column is within theta_w (the points the workstation keeps), red where it
  is wider (computed here with theta_w lifted, to show where they would lie).
  Both follow the visible stripe, including its steep and broken segments;
  `tests/stripe/test_real_images.py` checks that every kept centre lies on
  its column's lit band.

{chr(10).join(pictures)}

## Our centres and FabScanPi's

On the real FabScanPi turn (`stripescan import fabscan`, docs/real_scanners.md) our
points lie 0.15 mm (median) from FabScanPi's own. The centres differ by method:
FabScanPi blurs the red channel (5 x 5 box), keeps values over a threshold of 30,
keeps 3 px either side of each row's peak (a 7-px window) and takes the centre of
mass, then smooths the centres along each run of rows with a Gaussian of sigma 2
rows. Ours are per column of the turned frame, with no blur and no smoothing along
the line, theta_g = 70 DN, and the gray gravity over the 31-px window above
`b + 0.1 (peak - b)` (or Steger's line centre). On a 12-14 px wide stripe FabScanPi's
7-px window sees only the stripe's core, ours the whole profile: where the profile is
not symmetric (a glow on one side, a slanted or scattering surface) ours follows the
mass of the whole profile, FabScanPi's the peak's. Triangulated the same way (without
undistortion), our gravity points lie 0.045 mm median and 0.19 mm at the 90th
percentile from FabScanPi's; Steger, which also follows the peak, comes closer
(0.087 mm median with undistortion, against 0.150 mm for gravity). Most of the
0.15 mm is that we undistort the rays with the calibration's distortion and
FabScanPi does not. theta_w: with the paper's 25 px only 12.6 % of this turn's lit
columns give centres; the import takes theta_w from the recording (31.0 px, 99.5 %).
""")
    print(f"wrote {args.out / 'real_images.md'}")


if __name__ == "__main__":
    main()
