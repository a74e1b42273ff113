"""What every command shares: the click group, exit codes, ``_fail``, ``--set``, error exits.

Exit codes (:data:`EXIT_CODES`): 0 the command ran and succeeded; 1 it ran and the simulation
failed (the status is in its output); 2 bad input or usage (one line per problem, naming the
key path); 3 an internal error (one line; ``--debug`` shows the traceback); 141 its output's
reader left (``arftc list | head -1``: quietly, as a command ended by SIGPIPE). No traceback
reaches the user without ``--debug``.
"""

from __future__ import annotations

import errno
import math
import os
import sys
import traceback
import warnings
import zipfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

import click

from .._fields import number
from .._limits import DEFAULT_LIMITS, LIMITS_DOC, set_limit
from .._validation import ConfigError
from .._version import __version__

if TYPE_CHECKING:  # imported where used: the CLI starts without the engine
    from ..scenarios.scenario import Scenario
    from ..simulate.result import Result

EXIT_OK, EXIT_FAILED, EXIT_INPUT, EXIT_INTERNAL = 0, 1, 2, 3
EXIT_PIPE = 128 + 13  # the shell's status of a command ended by SIGPIPE
EXIT_CODES = {
    EXIT_OK: "ran and succeeded",
    EXIT_FAILED: "ran and the simulation failed (its status is in the output)",
    EXIT_INPUT: "bad input or usage (one line per problem, naming the key path)",
    EXIT_INTERNAL: "internal error (one line; --debug shows the traceback)",
    EXIT_PIPE: "the reader of its output left, e.g. | head (quietly, as SIGPIPE ends a command)",
}
MAX_ECHO = 600
"""Longest message line echoed to the user (longer values are cut, the length is said)."""
MAX_WARNINGS = 5
"""Repeats of one warning shown before the rest are only counted."""


def clip(text: str, limit: int = MAX_ECHO) -> str:
    """``text`` cut to ``limit`` characters, saying how much was left out.

    Parameters
    ----------
    text : str
    limit : int

    Returns
    -------
    str
    """
    text = str(text)
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text) - limit} more characters)"


def _fail(msg: str, code: int = EXIT_INPUT) -> NoReturn:
    for line in str(msg).splitlines()[:50] or [""]:
        click.echo(clip(f"error: {line}"), err=True)
    sys.exit(code)


class _Warnings:
    """``warnings.showwarning`` for the CLI: ``warning: message`` lines, repeats capped."""

    def __init__(self) -> None:
        self.seen: dict[str, int] = {}

    def __call__(self, message: Any, category: Any, *args: Any, **kw: Any) -> None:
        text = clip(str(message))
        n = self.seen[text] = self.seen.get(text, 0) + 1
        if n <= MAX_WARNINGS:
            click.echo(f"warning: {text}", err=True)

    def summary(self) -> None:
        extra = sum(n - MAX_WARNINGS for n in self.seen.values() if n > MAX_WARNINGS)
        if extra:
            click.echo(f"warning: {extra} repeated warnings not shown", err=True)


def _debug_requested(ctx: click.Context) -> bool:
    root = ctx.find_root()
    return bool(root.params.get("debug")) or os.environ.get("ARFTC_DEBUG", "") not in ("", "0")


_USER_PATH_ERRORS = {errno.ENAMETOOLONG, errno.ELOOP}
"""Errors of a path the user gave, wherever it is first used: bad input (exit 2)."""


class ArftcGroup(click.Group):
    """The ``arftc`` group: maps every way of failing onto the documented exit codes."""

    def main(self, args: Any = None, *a: Any, **kw: Any) -> Any:
        # ``--debug`` is accepted anywhere on the line (``arftc run X --debug``)
        argv = list(sys.argv[1:] if args is None else args)
        if "--debug" in argv:
            argv = ["--debug", *(x for x in argv if x != "--debug")]
        return super().main(argv, *a, **kw)

    def invoke(self, ctx: click.Context) -> Any:
        shown = _Warnings()
        old = warnings.showwarning
        warnings.showwarning = shown
        try:
            return super().invoke(ctx)
        except (click.exceptions.Exit, click.Abort):
            raise
        except click.ClickException as exc:
            if exc.exit_code == EXIT_FAILED:  # e.g. click.FileError: bad input, not a failed run
                exc.exit_code = EXIT_INPUT  # type: ignore[misc]  # click's stub: a ClassVar
            raise
        except KeyboardInterrupt:
            click.echo("interrupted", err=True)
            sys.exit(130)
        except BrokenPipeError:  # stdout's reader left (`| head`): nothing more to say
            _pipe_closed()
        except ConfigError as exc:  # bad input found late: still exit 2, no traceback
            _fail(str(exc))
        except OSError as exc:
            if exc.errno not in _USER_PATH_ERRORS:
                _internal(ctx, exc)
            _fail(f"{exc.filename}: {exc.strerror}" if exc.filename else str(exc))
        except ValueError as exc:
            from ..config import ScenarioError

            if not isinstance(exc, ScenarioError):
                _internal(ctx, exc)
            with user_errors():
                raise
        except Exception as exc:  # noqa: BLE001  (the one place that turns bugs into exit 3)
            _internal(ctx, exc)
        finally:
            warnings.showwarning = old
            shown.summary()


def _pipe_closed() -> NoReturn:
    """Exit :data:`EXIT_PIPE` without a word: stdout now goes to the null device, so that
    its flush at exit does not fail again (the recipe of Python's :mod:`signal` docs)."""
    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except (OSError, ValueError):  # no file descriptor (a test's captured stdout)
        pass
    sys.exit(EXIT_PIPE)


def _internal(ctx: click.Context, exc: BaseException) -> None:
    """Exit 3 with one line (the traceback only with ``--debug``)."""
    debug = _debug_requested(ctx)
    if debug:
        traceback.print_exception(exc)
    text = str(exc).strip().splitlines()
    what = clip(f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__)
    hint = "" if debug else "; run again with --debug to see the traceback"
    click.echo(f"internal error: {what}{hint}", err=True)
    sys.exit(EXIT_INTERNAL)


def _set_limits(ctx: click.Context, param: click.Parameter, values: tuple[str, ...]) -> None:
    for item in values:
        key, sep, raw = item.partition("=")
        try:
            value = int(raw.strip().replace("_", "")) if sep else None
        except ValueError:
            value = None
        if value is None or key.strip() not in DEFAULT_LIMITS or value < 1:
            raise click.BadParameter(
                clip(
                    f"expected KEY=N with N a positive integer and KEY one of "
                    f"{', '.join(DEFAULT_LIMITS)}; got {item!r}"
                ),
                param_hint="--limit",
            )
        set_limit(key.strip(), value)


def finite(
    *, gt: float | None = None, ge: float | None = None
) -> Callable[[click.Context, click.Parameter, float | None], float | None]:
    """The callback of a float option: exit 2 unless its value is finite (and > ``gt``,
    >= ``ge``). Click's ``float`` takes ``nan`` and ``inf``, which no option means.

    Parameters
    ----------
    gt, ge : float, optional
        The open or closed lower bound.

    Returns
    -------
    callable
        ``callback(ctx, param, value)`` giving the value back (None: not given).
    """

    def check(ctx: click.Context, param: click.Parameter, value: float | None) -> float | None:
        if value is None:
            return None
        ok = math.isfinite(value) and (gt is None or value > gt) and (ge is None or value >= ge)
        if not ok:
            bound = (
                f" and > {gt:g}" if gt is not None else f" and >= {ge:g}" if ge is not None else ""
            )
            name = param.opts[0] if param.opts else str(param.name)
            _fail(f"{name}: must be finite{bound}, got {number(value)}")
        return value

    return check


def float_option(
    name: str, help: str, default: float | None = None, **bounds: float
) -> Callable[[Any], Any]:
    """A float option refusing nan, inf and values outside ``bounds`` (:func:`finite`'s
    ``gt``, ``ge``) before any work; its default shown when it has one."""
    return click.option(
        name,
        type=float,
        default=default,
        show_default=default is not None,
        callback=finite(**bounds),
        help=help,
    )


EPILOG = (
    "Exit codes: "
    + "; ".join(f"{k} {v}" for k, v in EXIT_CODES.items())
    + ". Limits (raise with --limit KEY=N or ARFTC_LIMIT_KEY=N): "
    + LIMITS_DOC
    + "."
)


@click.group(cls=ArftcGroup, epilog=EPILOG)
@click.version_option(__version__, prog_name="arftc")
@click.option(
    "--debug",
    is_flag=True,
    help="Show the traceback of an internal error (exit 3); accepted anywhere on the line.",
)
@click.option(
    "--limit",
    "limits",
    multiple=True,
    metavar="KEY=N",
    callback=_set_limits,
    expose_value=False,
    help="Raise (or lower) a resource limit for this command (repeatable); see below.",
)
def main(debug: bool) -> None:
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
        for line in exc.lines()[:50]:
            click.echo(clip(line), err=True)
        if len(exc.lines()) > 50:
            click.echo(f"... and {len(exc.lines()) - 50} more problems", err=True)
        sys.exit(EXIT_INPUT)
    except ConfigError as exc:
        _fail(str(exc))


def parse_sets(sets: tuple[str, ...]) -> dict[str, Any]:
    from ..config import parse_sets as parse

    with user_errors():
        return parse(sets)
    raise AssertionError  # pragma: no cover


def load_scenario_or_exit(
    target: str, sets: tuple[str, ...], extra: dict[str, Any] | None = None
) -> Scenario:
    """The scenario of a built-in ID or file with ``--set`` overrides; user errors exit 2."""
    from ..config import load_scenario

    overrides = {**(extra or {}), **parse_sets(sets)}
    with user_errors():
        return load_scenario(target, overrides)


def usable_out(what: str) -> Callable[[click.Context, click.Parameter, Any], Any]:
    """The callback of an ``--out`` option: exit 2 if it names a device, a named pipe or a
    socket (``--out /dev/null``), before any work. A file renamed over one would replace
    it, a path stem next to it would write ``/dev/null.csv``, and ``mkdir`` says "File
    exists" of it.

    Parameters
    ----------
    what : str
        What ``--out`` should be (``"a directory"``, ``"a file"``), for the message.

    Returns
    -------
    callable
        ``callback(ctx, param, value)`` giving the value back.
    """

    def check(ctx: click.Context, param: click.Parameter, value: Any) -> Any:
        from ..core.files import special_kind

        if value is not None and (kind := special_kind(value)):
            name = param.opts[0] if param.opts else str(param.name)
            _fail(f"{name} {clip(str(value))}: is {kind}, not {what}")
        return value

    return check


_OUT_PATHS: dict[str, click.Path] = {
    "a directory": click.Path(file_okay=False),
    "a file": click.Path(dir_okay=False),
    "a directory or a path": click.Path(),
}


def out_option(what: str, help: str, **kw: Any) -> Callable[[Any], Any]:
    """``--out``: a path of the kind ``what`` (``"a directory"``, ``"a file"`` or ``"a
    directory or a path"``), refused before any work when unusable (:func:`usable_out`);
    ``kw`` are more :func:`click.option` arguments (``default`` None unless given)."""
    return click.option(
        "--out",
        "out",
        type=_OUT_PATHS[what],
        callback=usable_out(what),
        help=help,
        **{"default": None, **kw},
    )


def writable_dir_or_exit(out: str | Path) -> None:
    """Exit 2 unless files can be written in the directory ``out`` (created if missing).

    Checked before the work, so an ``--out`` that is a file, a device or under one is
    reported at once, as one line, rather than as an internal error after the work.
    """
    from ..core.files import cannot_write, check_writable

    try:
        check_writable(out)
    except OSError as exc:
        _fail(f"{clip(str(out))}: {cannot_write(exc)}")


def load_result_or_exit(path: str | Path, where: str | None = None) -> Result:
    """A result saved by ``arftc run`` or :meth:`Result.save`, from the file ``path`` names
    (``.npz``, ``.h5`` or ``.mat``) or, without a suffix, the first of those that exists
    (:func:`~arftc.simulate.result.result_file`); a missing, unreadable or damaged one (or a
    ``.csv`` / ``.json``, which cannot rebuild a result) exits 2 saying why, after ``where``
    (default: the path)."""
    from ..simulate.result import UNREADABLE, Result, result_file

    label = where or clip(str(path))
    try:
        p = result_file(path)
    except (FileNotFoundError, ValueError) as exc:  # nothing, or nothing readable, there
        _fail(f"{label}: {exc}")
    try:
        return Result.load(p)
    except ConfigError as exc:  # over a resource limit: the reason names it
        _fail(f"{label}: {exc.reason}")
    except ValueError as exc:
        said = str(exc).removeprefix(f"{p}: ")
        if said.startswith(UNREADABLE):  # (the reader's error, already said)
            _fail(f"{label}: {clip(said)}")
        _fail(f"{label}: {UNREADABLE} ({type(exc).__name__}: {clip(str(exc))})")
    except (OSError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        _fail(f"{label}: {UNREADABLE} ({type(exc).__name__}: {clip(str(exc))})")
