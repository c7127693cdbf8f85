"""ASW and centres of an uploaded stripe image (the /api/asw route).

One image is decoded and measured at a time: an image up to the 64 Mpx limit takes
hundreds of MB and seconds, so a second upload meanwhile is refused (503, Retry-After)
rather than doubling both.
"""

from __future__ import annotations

import threading

from stripescan.imageio import Channel, ImageReadError, read_stripe_image
from stripescan.schemas.config import AswPublic, CentersPublic
from stripescan.service.errors import InvalidRequest, Unavailable
from stripescan.stripe import BpnnModel, WidthMethod, extract_centers, measure_asw

BUSY = "an image is being measured: try again in a moment"
BUSY_RETRY_S = 1


class ImageMeasurer:
    """Measures uploaded stripe images one at a time (one per app: ``app.state.measurer``)."""

    def __init__(self) -> None:
        self._measuring = threading.Lock()

    def measure(self, data: bytes, *, model: BpnnModel, method: WidthMethod, interval: int,
                channel: Channel, vertical: bool) -> AswPublic:
        """:func:`measure_upload`, or 503 (Retry-After) while another image is measured."""
        if not self._measuring.acquire(blocking=False):
            raise Unavailable(BUSY, retry_after_s=BUSY_RETRY_S)
        try:
            return measure_upload(data, model=model, method=method, interval=interval,
                                  channel=channel, vertical=vertical)
        finally:
            self._measuring.release()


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
    return _measure(data, model=model, method=method, interval=interval, channel=channel,
                    vertical=vertical)


def _measure(
    data: bytes, *, model: BpnnModel, method: WidthMethod, interval: int, channel: Channel,
    vertical: bool,
) -> AswPublic:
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
