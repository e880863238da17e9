"""The project's base errors. Each carries a stable `code`; the HTTP layer maps them to problem responses."""

from __future__ import annotations

import difflib
from collections.abc import Iterable


ECHO_CHARS = 80


def shown(value: str) -> str:
    """`value` quoted for an error message, cut to ECHO_CHARS characters: errors never echo a long input whole."""
    return repr(value if len(value) <= ECHO_CHARS else value[:ECHO_CHARS] + "…")


def did_you_mean(name: str, known: Iterable[str]) -> str | None:
    """`did you mean X?` for the one of `known` that `name` misspells, miscases or inflects, if one is close
    enough (no name is over 200 characters: a longer input gets no guess, and costs no comparisons). A known
    name that the input only adds up to 3 letters to comes first ("slipped" → slip, not stripped)."""
    if len(name) > 200:
        return None
    by_lower = {k.lower(): k for k in known}
    low = name.lower()
    stems = [k for k in by_lower if len(k) >= 3 and low.startswith(k) and len(low) - len(k) <= 3]
    if stems:
        return f"did you mean {by_lower[max(stems, key=len)]}?"
    close = difflib.get_close_matches(low, list(by_lower), n=1, cutoff=0.75)
    return f"did you mean {by_lower[close[0]]}?" if close else None


class IrmkgError(Exception):
    """Base of every error the project raises on purpose."""

    code = "irmkg_error"

    def __init__(self, message: str, *, details: list[str] | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.details = details or []

    def __str__(self) -> str:
        if not self.details:
            return self.message
        shown = self.details[:50]
        more = f"\n  … and {len(self.details) - 50} more" if len(self.details) > 50 else ""
        return self.message + "\n" + "\n".join(f"  {d}" for d in shown) + more


class InputFileError(IrmkgError):
    """A schema, object-world, seed or upload file is malformed; the message names file, line or key."""

    code = "invalid_file"


class SchemaViolation(IrmkgError):
    """Triples that break the graph schema (unknown relation, wrong entity type, closed vocabulary)."""

    code = "schema_violation"
