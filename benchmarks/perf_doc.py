"""Writes a benchmark's table into docs/performance.md, between its begin/end markers."""

from __future__ import annotations

from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "performance.md"


def write_section(marker: str, lines: list[str], heading: str) -> None:
    """Replaces the text between ``<!-- marker:begin -->`` and ``<!-- marker:end -->`` with
    ``lines``; appends the section under ``heading`` if the markers are not there yet."""
    begin, end = f"<!-- {marker}:begin -->", f"<!-- {marker}:end -->"
    block = "\n".join([begin, *lines, end])
    text = DOC.read_text() if DOC.exists() else "# Performance\n"
    if begin in text:
        head, rest = text.split(begin, 1)
        text = head + block + rest.split(end, 1)[1]
    else:
        text = text.rstrip() + f"\n\n## {heading}\n\n" + block + "\n"
    DOC.write_text(text)
