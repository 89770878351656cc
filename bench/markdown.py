"""Marked sections of a generated markdown file, rewritten in place (REPORT.md's studies and unknown maps)."""

from __future__ import annotations

from pathlib import Path

from bench.atomic import write_text

#: a new section goes before this heading when the file has no marked section yet
BEFORE = "## Differences from the paper"


def splice_block(text: str, begin: str, end: str, body: str, before: str = BEFORE) -> str:
    """``text`` with the block between the markers ``begin`` and ``end`` replaced by ``body`` (markers kept),
    or the marked block inserted before the heading ``before`` (appended when the text has neither)."""
    block = f"{begin}\n{body}\n{end}"
    if begin in text and end in text:
        head, rest = text.split(begin, 1)
        return head + block + rest.split(end, 1)[1]
    if before in text:
        head, rest = text.split(before, 1)
        return f"{head}{block}\n\n{before}{rest}"
    return f"{text.rstrip()}\n\n{block}\n"


def refresh_section(path: Path, begin: str, end: str, body: str) -> Path | None:
    """Rewrite the marked section of the file at ``path`` (atomically); ``None`` when there is no such file."""
    if not path.exists():
        return None
    return write_text(path, splice_block(path.read_text(), begin, end, body))
