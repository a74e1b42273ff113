"""Closed-loop assembly, integration and results."""
