"""Bridges to other tools (python-control)."""
