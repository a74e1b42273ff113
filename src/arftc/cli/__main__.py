"""``python -m arftc.cli``."""

from . import main

main()
