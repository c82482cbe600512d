"""How a ``/mm/plan`` chunk names its plan (pure: the nodes and the bag reader share it).

A plan is named by its start time, the ``t`` of its row 0. A reader that joins mid-plan never
sees row 0, so every chunk carries the name in its table label (``table_msg``'s third, unit
dimension): ``plan_t0=<repr of the name>``, with ``;window`` appended when the chunk is a
window resend (the rows the writer holds, re-sent when a reader matched), the one mid-plan chunk
a reader may begin its copy with. A chunk without a label (bags recorded before chunks were
named) is named by its row 0 when it starts at index 0, and is unnamed (it continues the plan
held) otherwise.
"""

from __future__ import annotations

import math
from typing import NamedTuple

__all__ = ["ChunkName", "chunk_label", "read_chunk_label"]

_NAME_KEY = "plan_t0="
_WINDOW_TAG = "window"


class ChunkName(NamedTuple):
    """What a chunk says of its plan.

    Attributes:
        name: The plan's name [s]; NaN for an unnamed chunk past row 0 (it continues the plan held).
        window: The chunk is (part of) a window resend.
    """

    name: float
    window: bool


def chunk_label(name: float, window: bool = False) -> str:
    """The label of a chunk of the plan named ``name`` [s] (``repr``: the float reads back exactly)."""
    return f"{_NAME_KEY}{float(name)!r}" + (f";{_WINDOW_TAG}" if window else "")


def read_chunk_label(label: str, first_index: int, first_t: float) -> ChunkName:
    """The plan a chunk names, from its label, its first row's plan index and that row's ``t`` [s].

    Raises:
        ValueError: a label that is not a plan chunk's (or names no finite time).
    """
    if not label:
        return ChunkName(float(first_t) if first_index == 0 else math.nan, False)
    head, _, tag = label.partition(";")
    if not head.startswith(_NAME_KEY) or tag not in ("", _WINDOW_TAG):
        raise ValueError(f"plan chunk label {label!r} is not '{_NAME_KEY}<t0>[;{_WINDOW_TAG}]'")
    name = float(head[len(_NAME_KEY):])
    if not math.isfinite(name):
        raise ValueError(f"plan chunk label {label!r} names no finite plan start")
    return ChunkName(name, tag == _WINDOW_TAG)
