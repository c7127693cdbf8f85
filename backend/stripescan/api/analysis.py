"""ASW and centres of an uploaded stripe image (the /api/asw route)."""

from __future__ import annotations

from stripescan.api.errors import InvalidRequest
from stripescan.api.schemas import AswPublic, CentersPublic
from stripescan.imageio import Channel, ImageReadError, read_stripe_image
from stripescan.stripe import BpnnModel, WidthMethod, extract_centers, measure_asw


def measure_upload(
    data: bytes,
    *,
    model: BpnnModel,
    method: WidthMethod,
    interval: int,
    channel: Channel,
    vertical: bool,
) -> AswPublic:
    """Decode an uploaded stripe image and measure it with the workstation's ``model``.

    Raises:
        InvalidRequest: the bytes are not a usable image (the message says why).
    """
    try:
        image = read_stripe_image(data, channel=channel, vertical=vertical)
    except ImageReadError as exc:
        raise InvalidRequest("file", str(exc)) from None
    asw = measure_asw(image, method=method, interval=interval, model=model)
    centers = extract_centers(image, interval=interval, model=model)
    return AswPublic(
        asw_px=asw.asw,
        effective_columns=asw.effective_columns,
        widths_px=[round(float(w), 4) for w in asw.widths],
        columns=[int(c) for c in asw.columns],
        centers=CentersPublic(
            columns=[int(c) for c in centers.columns],
            rows=[round(float(r), 4) for r in centers.rows],
        ),
        height=int(image.shape[0]),
        width=int(image.shape[1]),
        method=asw.method,
        interval=asw.interval,
        reason=asw.reason,
    )
