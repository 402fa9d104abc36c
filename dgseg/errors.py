"""Errors the user sees: one line naming the key, the value and what is allowed (exit status 2)."""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from typing import Any


class CaseError(ValueError):
    """A case file (or command line) that cannot be run: ``key = value: what is allowed``.

    The CLI prints ``str(err)`` as a single line and exits with status 2, before any output exists.
    """

    def __init__(self, key: str, value: Any, allowed: str) -> None:
        self.key = key
        self.value = value
        self.allowed = allowed
        super().__init__(f"{key} = {value!r}: {allowed}")


def unknown_key_error(key: str, valid: Iterable[str]) -> CaseError:
    """A ``CaseError`` for an unknown key, suggesting the nearest valid key."""
    valid = sorted(valid)
    near = difflib.get_close_matches(key.rsplit(".", 1)[-1], valid, n=1)
    hint = f"did you mean '{near[0]}'? " if near else ""
    return CaseError(key, "<unknown key>", f"{hint}allowed keys here: {', '.join(valid)}")


class RunStopped(RuntimeError):
    """A run that started but could not go on (the DG solver diverged, a DEM contact blew up).

    The CLI prints ``str(err)`` as one line and exits with status 1; every output step saved
    before the stop stays readable.
    """
