"""What every command shares: the click group, ``_fail``, the ``--set`` option, error exits."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import click

from .._validation import ConfigError
from .._version import __version__


def _fail(msg: str, code: int = 2) -> None:
    click.echo(f"error: {msg}", err=True)
    sys.exit(code)


@click.group()
@click.version_option(__version__, prog_name="arftc")
def main() -> None:
    """Adaptive robust fault-tolerant control (ARFTC): simulate, reproduce, compare."""


SETS_HELP = (
    "Override a key of the scenario file, KEY=VALUE with KEY its key path and VALUE a TOML "
    "value, e.g. simulation.t_final=31, faults[0].eta=0.5, controller.c=[2.0,12.0] (repeatable)."
)


def sets_option(fn: Any) -> Any:
    """``--set KEY=VALUE`` (repeatable): the one override grammar of every command."""
    return click.option("--set", "sets", multiple=True, metavar="KEY=VALUE", help=SETS_HELP)(fn)


@contextmanager
def user_errors() -> Iterator[None]:
    """Print a ScenarioError's lines (or a ConfigError) on stderr and exit 2: no traceback."""
    from ..config import ScenarioError

    try:
        yield
    except ScenarioError as exc:
        for line in exc.lines():
            click.echo(line, err=True)
        sys.exit(2)
    except ConfigError as exc:
        _fail(str(exc))


def parse_sets(sets: tuple[str, ...]) -> dict[str, Any]:
    from ..config import parse_sets as parse

    with user_errors():
        return parse(sets)
    raise AssertionError  # pragma: no cover


def load_scenario_or_exit(target: str, sets: tuple[str, ...], extra: dict[str, Any] | None = None):  # type: ignore[no-untyped-def]
    """The scenario of a built-in ID or file with ``--set`` overrides; user errors exit 2."""
    from ..config import load_scenario

    overrides = {**(extra or {}), **parse_sets(sets)}
    with user_errors():
        return load_scenario(target, overrides)
