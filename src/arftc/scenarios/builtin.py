"""Registry of built-in scenarios by versioned ID."""

from __future__ import annotations

from collections.abc import Callable

from .endurance import ENDURANCE
from .gallery import GALLERY
from .paper import paper_scenario
from .scenario import Scenario

__all__ = ["BUILTIN", "builtin_ids", "get_builtin"]

BUILTIN: dict[str, Callable[[], Scenario]] = {
    "paper-case1-v1": lambda: paper_scenario(1),
    "paper-case2-v1": lambda: paper_scenario(2),
    "paper-case3-v1": lambda: paper_scenario(3),
    "paper-case1-printed-v1": lambda: paper_scenario(1, "printed"),
    "paper-case2-printed-v1": lambda: paper_scenario(2, "printed"),
    "paper-case3-printed-v1": lambda: paper_scenario(3, "printed"),
    "paper-case1-negb-v1": lambda: paper_scenario(1, negate_b=True),
    "paper-case1-rac-v1": lambda: paper_scenario(1, controller="RAC"),
    "paper-case2-rac-v1": lambda: paper_scenario(2, controller="RAC"),
    "paper-case3-rac-v1": lambda: paper_scenario(3, controller="RAC"),
    "paper-case2-rac-gain-matched-v1": lambda: paper_scenario(2, "gain-matched", controller="RAC"),
    **GALLERY,
    **ENDURANCE,
}


def builtin_ids() -> list[str]:
    return list(BUILTIN)


def get_builtin(scenario_id: str) -> Scenario:
    """The built-in scenario with this ID (``KeyError`` listing the known IDs otherwise)."""
    try:
        return BUILTIN[scenario_id]()
    except KeyError:
        raise KeyError(
            f"unknown scenario {scenario_id!r}; built-in: {', '.join(BUILTIN)}"
        ) from None
