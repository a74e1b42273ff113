"""What every command shares: the click group, ``_fail``, ``--set`` parsing and loading."""

from __future__ import annotations

import sys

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


def _load_scenario_or_exit(
    target: str, sets: tuple[str, ...], extra: dict[str, object] | None = None
):  # type: ignore[no-untyped-def]
    """The scenario of a built-in ID or file with ``--set`` overrides; user errors exit 2."""
    from ..scenarios.schema import ScenarioError
    from ..scenarios.toml_io import load_scenario

    try:
        overrides = {**(extra or {}), **_parse_sets(sets)}
        return load_scenario(target, overrides)
    except ScenarioError as exc:
        for line in exc.lines():
            click.echo(line, err=True)
        sys.exit(2)
    except ConfigError as exc:
        _fail(str(exc))


def _parse_sets(items: tuple[str, ...]) -> dict[str, object]:
    """``key=value`` pairs; values are TOML literals (numbers, arrays, strings, booleans), never code."""
    import tomllib

    out: dict[str, object] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError("--set", f"expected key=value, got {item!r}")
        try:
            out[key] = tomllib.loads(f"v = {raw.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            out[key] = raw.strip()  # a bare word: keep as string (e.g. law=literal)
    return out
