"""The package version (a bottom module: lower modules import it from here, not the root)."""

__version__ = "0.1.0"
