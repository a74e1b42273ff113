"""Findings of ``arftc check``: one verdict per condition, with its numbers, and their formatting."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from ..core.files import json_ready

__all__ = ["Finding", "exit_code", "format_findings", "findings_json"]

Verdict = Literal["PASS", "FAIL", "UNKNOWN"]


@dataclass(frozen=True)
class Finding:
    """One checked condition.

    Parameters
    ----------
    key : str
        Stable identifier (``dynamic_gain.gamma``, ``assumption1``, ...).
    title : str
        What was checked, with its equation or assumption number.
    verdict : {"PASS", "FAIL", "UNKNOWN"}
        UNKNOWN: the condition could not be decided (not applicable, not computable).
    summary : str
        One line with the deciding numbers.
    details : tuple of str
        Further lines (how it was computed, the numbers behind the verdict).
    numbers : dict
        The machine-readable numbers (``--json``).
    fix : tuple of str
        ``--fix`` suggestions (only where the verdict is FAIL).
    """

    key: str
    title: str
    verdict: Verdict
    summary: str
    details: tuple[str, ...] = ()
    numbers: dict[str, Any] = field(default_factory=dict)
    fix: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.verdict not in ("PASS", "FAIL", "UNKNOWN"):
            raise ValueError(f"verdict must be PASS, FAIL or UNKNOWN, got {self.verdict!r}")

    def to_dict(self) -> dict[str, Any]:
        return {
            "key": self.key,
            "title": self.title,
            "verdict": self.verdict,
            "summary": self.summary,
            "details": list(self.details),
            "numbers": json_ready(self.numbers),
            "fix": list(self.fix),
        }


def exit_code(findings: list[Finding]) -> int:
    """0 when every finding is PASS or UNKNOWN, 1 when any is FAIL."""
    return 1 if any(f.verdict == "FAIL" for f in findings) else 0


def format_findings(findings: list[Finding], *, fix: bool = False, details: bool = True) -> str:
    """The human-readable report: one block per finding, then the tally."""
    lines: list[str] = []
    for f in findings:
        lines.append(f"[{f.verdict:7s}] {f.title}")
        lines.append(f"          {f.summary}")
        if details:
            lines.extend(f"          {d}" for d in f.details)
        if fix and f.fix:
            lines.extend(f"    fix:  {s}" for s in f.fix)
        lines.append("")
    counts = {v: sum(f.verdict == v for f in findings) for v in ("PASS", "FAIL", "UNKNOWN")}
    lines.append(
        f"{counts['PASS']} PASS, {counts['FAIL']} FAIL, {counts['UNKNOWN']} UNKNOWN"
        + ("" if fix or not counts["FAIL"] else "  (--fix for suggestions)")
    )
    return "\n".join(lines)


def findings_json(findings: list[Finding]) -> list[dict[str, Any]]:
    """Plain-JSON form of the findings (``--json``, result metadata)."""
    return [f.to_dict() for f in findings]


def fmt(v: float, digits: int = 4) -> str:
    """A number for a report line."""
    if not np.isfinite(v):
        return "inf" if v > 0 else "-inf" if v < 0 else "nan"
    return f"{v:.{digits}g}"


def fmt_up(v: float, digits: int = 4) -> str:
    """The smallest number of ``digits`` significant digits that is ``>= v``, for a bound a
    design must meet: copied into a scenario, it meets it (2.41202 is "2.413", not the
    "2.412" of :func:`fmt`, which fails the check it was suggested for)."""
    if not np.isfinite(v) or v == 0:
        return fmt(v, digits)
    for d in range(digits, 18):
        text = fmt(v, d)
        if float(text) >= v:
            return text
        step = 10.0 ** (np.floor(np.log10(abs(v))) - d + 1)
        up = fmt(float(text) + step, d)
        if float(up) >= v:
            return up
    return repr(float(v))


def fmt_apart(a: float, b: float, digits: int = 4) -> tuple[str, str]:
    """``a`` and ``b`` with the digits that tell them apart (``9.648`` against ``9.648`` is
    ``9.6480`` against ``9.6481``), at least ``digits``."""
    for d in range(digits, 18):
        sa, sb = fmt(a, d), fmt(b, d)
        if sa != sb or a == b:
            return sa, sb
    return repr(float(a)), repr(float(b))
