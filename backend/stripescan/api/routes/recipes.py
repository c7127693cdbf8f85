"""``/api/recipes``: run setups saved under a name per part (saved, listed, loaded, deleted)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Query, status
from fastapi.responses import Response

from stripescan.api.deps import ManagerDep, TokenDep
from stripescan.api.responses import INVALID, MALFORMED, TOO_LARGE, UNAUTHORIZED, errors
from stripescan.recording.records import ScanConfig
from stripescan.schemas.common import PART_NAME_PATTERN
from stripescan.schemas.recipes import RecipeCreate, RecipePublic, RecipesPublic
from stripescan.service.errors import InvalidRequest, NotFound
from stripescan.service.placement import check_placement
from stripescan.store import Recipe, is_run_id, new_run_id, utc_now

router = APIRouter(prefix="/api/recipes", tags=["recipes"])

RecipeId = Annotated[str, Path(description="uuid4 hex")]
_ONE = errors({404: "unknown recipe", 422: INVALID})


def _public(recipe: Recipe) -> RecipePublic:
    return RecipePublic.model_validate(recipe, from_attributes=True)


@router.get("", responses=errors({422: INVALID}))
def read_recipes(manager: ManagerDep, part: Annotated[str | None, Query(
        pattern=PART_NAME_PATTERN, description="only this part's recipes")] = None,
                 ) -> RecipesPublic:
    """Recipes (of one part), by part then name."""
    data = [_public(r) for r in manager.store.recipes.list(part)]
    return RecipesPublic(data=data, count=len(data))


@router.post("", status_code=status.HTTP_201_CREATED,
             responses=errors({400: MALFORMED, 401: UNAUTHORIZED, 413: TOO_LARGE,
                               422: INVALID}))
def create_recipe(body: RecipeCreate, manager: ManagerDep,
                  _: TokenDep) -> RecipePublic:
    """Save a run setup under a name for its part (the same name again replaces it)."""
    setup = body.setup
    try:
        part = manager.parts.find(setup.part)
    except NotFound as exc:
        raise InvalidRequest("setup.part", str(exc)) from None
    try:  # the setup must fit where its part sits, as POST /api/scans holds it
        check_placement(part, ScanConfig(**setup.model_dump(
            exclude={"faults", "band_px", "target_px"})), kind=manager.settings.rig,
            stage_kind=manager.settings.stage_kind)
    except InvalidRequest as exc:
        raise InvalidRequest(f"setup.{exc.field}", str(exc)[len(exc.field) + 2:]) from None
    recipe = manager.store.recipes.save(new_run_id(), setup.part, body.name,
                                        setup.model_dump(mode="json"), utc_now())
    return _public(recipe)


@router.get("/{recipe_id}", responses=_ONE)
def read_recipe(recipe_id: RecipeId, manager: ManagerDep) -> RecipePublic:
    recipe = manager.store.recipes.get(recipe_id) if is_run_id(recipe_id) else None
    if recipe is None:
        raise NotFound(f"recipe {recipe_id!r} not found")
    return _public(recipe)


@router.delete("/{recipe_id}", status_code=status.HTTP_204_NO_CONTENT,
               response_class=Response,
               responses=errors({401: UNAUTHORIZED, 404: "unknown recipe", 422: INVALID}))
def delete_recipe(recipe_id: RecipeId, manager: ManagerDep, _: TokenDep) -> Response:
    if not (is_run_id(recipe_id) and manager.store.recipes.delete(recipe_id)):
        raise NotFound(f"recipe {recipe_id!r} not found")
    return Response(status_code=status.HTTP_204_NO_CONTENT)
