"""Markdown templates of the generated documents, and small formatting helpers.

Templates are ``string.Template`` files (``$name`` placeholders, ``$$`` for a dollar sign)
kept as package data, e.g. ``harness/verify/templates/peers.md``. Every placeholder must be
given a value: a missing one raises, so no section silently loses a number.
"""
from __future__ import annotations

import math
from importlib import resources
from string import Template
from typing import Any, Mapping

__all__ = ["count_word", "render_template", "sci"]

_WORDS = {0: "no", 1: "one", 2: "two", 3: "three", 4: "four", 5: "five", 6: "six", 7: "seven", 8: "eight",
          9: "nine", 10: "ten", 11: "eleven", 12: "twelve"}


def render_template(name: str, values: Mapping[str, Any], package: str = "harness.verify") -> str:
    """``templates/<name>`` of ``package`` with every ``$placeholder`` replaced by ``values``.

    Raises
    ------
    KeyError
        When the template has a placeholder that ``values`` lacks (the message names it).

    Examples
    --------
    >>> "$$" in render_template("document.md", {"sections": "", "command": "x"})
    False
    """
    text = (resources.files(package) / "templates" / name).read_text(encoding="utf-8")
    try:
        return Template(text).substitute(values)
    except KeyError as exc:
        raise KeyError(f"template {package}/templates/{name}: no value for ${exc.args[0]}") from None


def count_word(n: int) -> str:
    """``3`` -> ``"three"`` for the small counts prose uses; digits above twelve."""
    return _WORDS.get(int(n), str(int(n)))


def sci(x: float) -> str:
    """``1.2e-05``-style with one decimal; ``0`` for zero, ``inf``/``nan`` as such."""
    if x == 0.0:
        return "0"
    if not math.isfinite(x):
        return str(x)
    return f"{x:.1e}"
