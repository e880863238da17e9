"""The project's base errors. Each carries a stable `code`; the HTTP layer maps them to problem responses."""

from __future__ import annotations

import difflib
from collections.abc import Iterable


def did_you_mean(name: str, known: Iterable[str]) -> str | None:
    """`did you mean X?` for the one of `known` that `name` misspells or miscases, if one is close enough (no name
    is over 200 characters: a longer input gets no guess, and costs no comparisons)."""
    if len(name) > 200:
        return None
    by_lower = {k.lower(): k for k in known}
    close = difflib.get_close_matches(name.lower(), list(by_lower), n=1, cutoff=0.75)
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
