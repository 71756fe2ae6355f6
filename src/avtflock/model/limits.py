"""Limits of parameters that ``annotated_types`` cannot say, as ``Annotated`` markers.

Every parameter of a scenario is one dataclass field: its default, its limits in its type
(``Annotated[float, Gt(0)]``, ``annotated_types``) and its meaning in its class docstring.
pydantic checks the limits once, when a scenario file is loaded (:mod:`avtflock.io.config`),
under the scenario's rules: unknown keys are errors, NaN and ±inf are refused. Three more
limits, honoured by pydantic through its ``__get_pydantic_core_schema__`` hook (the model
does not import pydantic, nor depend on it):

- :data:`STRICT` — an integer, not a bool, a float or a string that looks like one;
- :data:`INF_ALLOWED` — +inf accepted (it means "no bound"); pair it with ``Gt`` / ``Ge``,
  which refuse NaN;
- :class:`TaggedBy` — a union of dataclasses told apart by a ``Literal`` field (``kind``).

Python code that builds the parameter objects itself is not checked: the limits are the
scenario file's.
"""

from __future__ import annotations

import typing
from typing import Any


class _Strict:
    def __get_pydantic_core_schema__(self, source: Any, handler: Any) -> Any:
        return {**handler(source), "strict": True}

    def __repr__(self) -> str:
        return "STRICT"


class _InfAllowed:
    def __get_pydantic_core_schema__(self, source: Any, handler: Any) -> Any:
        return {**handler(source), "allow_inf_nan": True}

    def __repr__(self) -> str:
        return "INF_ALLOWED"


#: ``Annotated[int, STRICT, Ge(1)]``: a true integer (``true``, ``6.0``, ``"6"`` refused).
STRICT = _Strict()
#: ``Annotated[float, INF_ALLOWED, Gt(0)]``: ``inf`` allowed (NaN still refused by ``Gt``).
INF_ALLOWED = _InfAllowed()


class TaggedBy:
    """``Annotated[A | B, TaggedBy("kind")]``: the member whose ``kind`` field (a one-value
    ``Literal``) equals the input's ``kind`` validates it; errors name that member's tag."""

    def __init__(self, key: str) -> None:
        self.key = key

    def __get_pydantic_core_schema__(self, source: Any, handler: Any) -> Any:
        choices = {}
        for member in typing.get_args(source):
            (tag,) = typing.get_args(typing.get_type_hints(member)[self.key])
            choices[tag] = handler.generate_schema(member)
        return {"type": "tagged-union", "choices": choices, "discriminator": self.key}

    def __repr__(self) -> str:
        return f"TaggedBy({self.key!r})"
