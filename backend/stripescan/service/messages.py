"""Every websocket message of ``/ws/scans/{id}`` and ``/ws/runs``: one model each
(docs/api.md).

A frame message carries :class:`stripescan.scan.FrameRecord`'s fields, generated from
it; ``GET /api/schema/messages`` serves the JSON schema of them all
(:func:`messages_json_schema`), as ``/openapi.json`` does for the HTTP bodies.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import BaseModel, Field, TypeAdapter

from stripescan.schemas.profiler import LiveProfile
from stripescan.schemas.scans import CompactFrame, ScanPublic, frame_model


class StateMessage(BaseModel):
    """Sent on connect, and again when a queued run starts."""

    type: Literal["state"] = "state"
    scan: ScanPublic
    trace: list[CompactFrame] = Field(description="frames so far")


class _FrameMessageType(BaseModel):
    type: Literal["frame"] = "frame"


if TYPE_CHECKING:  # mypy sees the plain model: generated fields are known at run time only
    FrameMessage = BaseModel
else:
    FrameMessage = frame_model(
        "FrameMessage",
        doc="One frame of the running scan: its FrameRecord, the run's points and progress.",
        base=_FrameMessageType,
        total_points=(int, Field(description="points of the run so far")),
        progress=(float, Field(description="0..1 along the scan range")),
    )


class FramesMessage(BaseModel):
    """Frames that queued up while the client was slow, in order. The event bus writes
    its text around the frames' own texts (:meth:`stripescan.service.events.Outgoing.batch`)."""

    type: Literal["frames"] = "frames"
    frames: list[FrameMessage]


class PreviewMessage(BaseModel):
    """Announces the binary JPEG message that follows it."""

    type: Literal["preview"] = "preview"
    index: int = Field(description="frame index of the picture")
    width: int = Field(description="JPEG width, px")
    height: int = Field(description="JPEG height, px")
    centers: list[tuple[float, float]] = Field(description="[col, row] in JPEG pixels")
    profile: LiveProfile | None = Field(
        default=None, description="the frame's live profile, mm (null: none could be made)")


class EndMessage(BaseModel):
    """The run ended (any final status); the server closes the socket next."""

    type: Literal["end"] = "end"
    scan: ScanPublic


WireMessage = StateMessage | FrameMessage | FramesMessage | PreviewMessage | EndMessage
"""A JSON text message of the websocket ``/ws/scans/{id}``."""

RunEvent = Literal["queued", "started", "state", "ended", "files_deleted", "imported"]
"""What changed of a run (``/ws/runs``): it was queued; it took the rig; its phase or an
abort of it changed; it ended (its ``status`` says how); its heavy files were deleted;
it was imported (or a turn reprocessed), finished at once."""


class RunsMessage(BaseModel):
    """``/ws/runs`` on connect: the newest runs, as GET /api/scans gives them."""

    type: Literal["runs"] = "runs"
    data: list[ScanPublic] = Field(description="the newest runs, newest first")
    count: int = Field(description="runs in all (not only these)")


class RunMessage(BaseModel):
    """``/ws/runs``: a run changed; ``scan`` is the run now. A slow client gets only the
    latest change of each run."""

    type: Literal["run"] = "run"
    event: RunEvent
    scan: ScanPublic


class RunDeletedMessage(BaseModel):
    """``/ws/runs``: a run was deleted with its files."""

    type: Literal["run_deleted"] = "run_deleted"
    id: str = Field(description="the deleted run's id")


FeedMessage = RunsMessage | RunMessage | RunDeletedMessage
"""A JSON text message of the websocket ``/ws/runs``."""

_MESSAGES: TypeAdapter[Any] = TypeAdapter(
    Annotated[WireMessage | FeedMessage, Field(discriminator="type")]
)


def messages_json_schema() -> dict[str, Any]:
    """The JSON schema of a websocket text message: ``oneOf`` the messages by their
    ``type``, each message's model (and ScanPublic, CompactFrame) under ``$defs``."""
    schema: dict[str, Any] = _MESSAGES.json_schema(mode="serialization")
    return schema


def parse_message(text: str) -> WireMessage | FeedMessage:
    """A websocket text message, validated as the message its ``type`` names.

    Raises:
        pydantic.ValidationError: it is no message, or not a valid one.
    """
    message: WireMessage | FeedMessage = _MESSAGES.validate_json(text)
    return message
