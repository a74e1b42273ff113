"""Command-line interface: thin, parses and calls the library.

One module per command group, each registering its commands on the one click group
:func:`main` of :mod:`._common` (which imports none of them: no import cycle).
"""

from . import campaign, check, reproduce, results, scenario, tune  # noqa: F401  (register the commands)
from ._common import main

__all__ = ["main"]

if __name__ == "__main__":  # pragma: no cover
    main()
