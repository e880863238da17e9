"""Reading and writing triple files (TSV with an optional `head relation tail` header, or CSV)."""

from __future__ import annotations

import codecs
import csv
import io
import re
from dataclasses import dataclass
from pathlib import Path

from app.errors import InputFileError

NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]{0,199}$")
HEADER = ("head", "relation", "tail")
# Field separators, for the hint when a line is one field: a spreadsheet set to a European locale writes its
# "CSV" with semicolons, and a TSV pasted from elsewhere may have commas.
SEPARATORS = {"\t": "tabs", ",": "commas", ";": "semicolons"}
KINDS = {"\t": "TSV", ",": "CSV"}


@dataclass(frozen=True)
class SourcedTriple:
    """A triple with where it came from, so errors can point at it."""

    head: str
    relation: str
    tail: str
    line: int | None = None
    at: str | None = None  # the place, when it is more than a line number: "seed.tsv:5", "triples[3]"

    def where(self) -> str:
        if self.at:
            return f"{self.at}: "
        return f"line {self.line}: " if self.line is not None else ""

    def __str__(self) -> str:
        return f"({self.head}, {self.relation}, {self.tail})"


def check_name(name: str) -> str | None:
    if not NAME_RE.match(name):
        return (f"{name!r} is not a valid entity name (letters, digits, '_', '.', '-'; "
                "starting with a letter or digit; at most 200 characters)")
    return None


def parse_triples(text: str, *, source: str, delimiter: str = "\t", file: str | None = None) -> list[SourcedTriple]:
    """Parse triples; every malformed line is reported with its number (`file:5` when read from a file), and
    nothing is returned then. A UTF-8 byte-order mark at the start is ignored."""
    text = text.removeprefix("\ufeff")  # spreadsheet programs write one

    def at(line: int) -> str:
        return f"{file}:{line}" if file else f"line {line}"

    rows = csv.reader(io.StringIO(text), delimiter=delimiter, quoting=csv.QUOTE_MINIMAL if delimiter == "," else csv.QUOTE_NONE)
    triples: list[SourcedTriple] = []
    problems: list[str] = []
    try:
        for row in rows:
            line = rows.line_num
            if not row or (len(row) == 1 and not row[0].strip()) or row[0].lstrip().startswith("#"):
                continue
            cells = [c.strip() for c in row]
            if not triples and not problems and tuple(c.lower() for c in cells) == HEADER:
                continue
            if len(cells) != 3:
                other = next((d for d in SEPARATORS if d != delimiter and len(row) == 1 and len(row[0].split(d)) == 3), None)
                hint = (f": it has 3 separated by {SEPARATORS[other]}, where this {KINDS[delimiter]} file takes "
                        f"{SEPARATORS[delimiter]}" if other else "")
                problems.append(f"{at(line)}: expected 3 fields (head, relation, tail), found {len(cells)}{hint}")
                continue
            bad = [m for m in (check_name(c) for c in cells) if m]
            if bad:
                problems.append(f"{at(line)}: " + "; ".join(bad))
                continue
            triples.append(SourcedTriple(*cells, line=line, at=at(line) if file else None))
    except csv.Error as exc:
        problems.append(f"{at(rows.line_num)}: {exc}")
    if problems:
        raise InputFileError(f"{source}: {len(problems)} malformed line(s)", details=problems)
    return triples


def utf8_text(data: bytes, source: str, *, file: bool = True) -> str:
    """`data` as UTF-8 text, or an error naming `source` (a file: `path:line`; else `source (line n)`), the line
    and the byte; a UTF-16 file (what a spreadsheet saves as "Unicode text") is named as such, since every other
    byte of it is a NUL."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        if data.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
            raise InputFileError(f"{source}: UTF-16 text (it begins with a UTF-16 byte-order mark, as a spreadsheet's "
                                 "\"Unicode text\" export does); save it as UTF-8") from None
        line = data[: exc.start].count(b"\n") + 1
        where = f"{source}:{line}" if file else f"{source} (line {line})"
        raise InputFileError(f"{where}: not valid UTF-8 (byte {exc.start})") from None


def read_triples_file(path: Path) -> list[SourcedTriple]:
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputFileError(f"{path}: file not found") from None
    return parse_triples(utf8_text(data, str(path)), source=str(path), delimiter="," if path.suffix.lower() == ".csv" else "\t", file=str(path))

