"""The error answers of each route, for ``/openapi.json``: one body model for all of them.

Every error body is :class:`ErrorPublic` (``{"detail"}``); a 422 is
:class:`ValidationErrorPublic`, which adds the invalid fields. Declaring 422 on a
route also replaces FastAPI's own validation-error schema, which this API does not
answer with.
"""

from __future__ import annotations

from typing import Any

from stripescan.schemas.errors import ErrorPublic, ValidationErrorPublic

Responses = dict[int | str, dict[str, Any]]

MALFORMED = "the body cannot be parsed (not UTF-8, or broken multipart framing)"
INVALID = "a field is invalid: detail names it"
UNAUTHORIZED = "a token is required"
TOO_LARGE = "the request body is larger than max_upload_bytes"
UNAVAILABLE = "the workstation cannot do it now (shutting down, storage full, model missing)"


def errors(described: dict[int, str]) -> Responses:
    """OpenAPI ``responses`` for these error statuses, each with its description."""
    return {
        code: {
            "model": ValidationErrorPublic if code == 422 else ErrorPublic,
            "description": text,
        }
        for code, text in sorted(described.items())
    }
