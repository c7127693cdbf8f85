"""The body of every error the API answers."""

from __future__ import annotations

from pydantic import BaseModel, Field


class ErrorPublic(BaseModel):
    """Every error the API answers (4xx, 5xx)."""

    detail: str = Field(description="what is wrong, one line")


class FieldErrorPublic(BaseModel):
    loc: list[str | int] = Field(description="where: body, query or path, then the field")
    msg: str
    type: str


class ValidationErrorPublic(ErrorPublic):
    """A request whose fields are invalid (422): ``detail`` names each field first."""

    errors: list[FieldErrorPublic] = Field(
        default_factory=list, description="each invalid field (validation errors only)"
    )
