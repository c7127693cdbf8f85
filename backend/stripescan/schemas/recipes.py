"""The bodies and answers of ``/api/recipes``: run setups saved under a name per part."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, ConfigDict, Field, field_validator

from stripescan.schemas.scans import ScanCreate

MAX_RECIPE_NAME_CHARS = 64


class RecipeCreate(BaseModel):
    """Save a run setup under a name; the part is the setup's. A recipe of the same part
    and name is replaced (it keeps its id)."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1, max_length=MAX_RECIPE_NAME_CHARS,
                      description="the operator's name for the setup, unique per part",
                      examples=["fine, secant"])
    setup: ScanCreate = Field(description="the scan body the recipe starts (POST /api/scans)")

    @field_validator("name")
    @classmethod
    def _printable(cls, name: str) -> str:
        name = name.strip()
        if not name or not name.isprintable():
            raise ValueError("must be printable text, not blank")
        return name


class RecipePublic(BaseModel):
    id: str = Field(description="uuid4 hex")
    part: str
    name: str
    setup: ScanCreate
    created_at: datetime
    updated_at: datetime


class RecipesPublic(BaseModel):
    data: list[RecipePublic]
    count: int
