"""``python -m arftc``: the ``arftc`` command."""

from .cli import main

if __name__ == "__main__":
    main(prog_name="arftc")
