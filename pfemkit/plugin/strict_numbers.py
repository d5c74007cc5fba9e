"""Numbers at the boundary: every float field of a scene or plugin model is finite, and a boolean
is never taken for a number.

Pydantic accepts `inf` and `nan` for a float and `true` for 1 by default: `inf` then passes every
"(0, inf)" range (`material.E = inf` would end in a ZeroDivisionError, `geometry.slope.La = inf`
in a ValueError) and `E = true` would become 1 Pa. `StrictNumbers` is the one base that refuses both, for
the kernel's sections and (through `PluginSettings`) for every plugin's settings.
"""

from __future__ import annotations

import typing
from typing import Any

from pydantic import BaseModel, ConfigDict, ValidationInfo, field_validator
from pydantic_core import PydanticCustomError


def _numeric(annotation) -> bool:
    """Whether an annotation asks for numbers (float or int anywhere in it) and never a boolean."""
    seen: set[Any] = set()

    def walk(a):
        if a in seen:
            return
        seen.add(a)
        yield a
        for arg in typing.get_args(a):
            yield from walk(arg)

    try:
        parts = list(walk(annotation))
    except TypeError:  # unhashable metadata in an Annotated: look no deeper
        parts = [annotation]
    return any(p in (float, int) for p in parts) and bool not in parts


def _has_bool(value) -> bool:
    if isinstance(value, bool):
        return True
    if isinstance(value, (list, tuple)):
        return any(_has_bool(v) for v in value)
    return False


class StrictNumbers(BaseModel):
    """Base of the scene sections and plugin settings: finite floats, no booleans for numbers."""

    model_config = ConfigDict(allow_inf_nan=False)

    @field_validator("*", mode="before")
    @classmethod
    def _no_bool_for_a_number(cls, value, info: ValidationInfo):
        field = cls.model_fields.get(info.field_name or "")
        if field is not None and _has_bool(value) and _numeric(field.annotation):
            raise PydanticCustomError("bool_for_number", "a number is required, not a boolean")
        return value


__all__ = ["StrictNumbers"]
