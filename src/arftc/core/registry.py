"""Type registries: a class registers itself under the string in one of its class attributes."""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

__all__ = ["registrar"]

C = TypeVar("C", bound=type)


def registrar(registry: dict[str, C], key_attr: str, what: str) -> Callable[[C], C]:
    """A class decorator adding classes to ``registry`` under ``cls.<key_attr>``.

    The key must be set on the class itself (not inherited); a second class under a
    taken key is refused (a typo would otherwise replace a built-in type silently).
    """

    def register(cls: C) -> C:
        key = cls.__dict__.get(key_attr)
        if not isinstance(key, str) or not key:
            raise TypeError(f"{cls.__name__} needs a class attribute {key_attr}: ClassVar[str]")
        if key in registry and registry[key] is not cls:
            raise TypeError(f"{what} type {key!r} is registered twice")
        registry[key] = cls
        return cls

    return register
