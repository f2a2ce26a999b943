"""The tuned examples that ship with the package: YAML files in RLlib's old format, one per paper
experiment, found by name (``damarl train quickstart``) or listed (``damarl examples``)."""

from __future__ import annotations

from pathlib import Path

DIRECTORY = Path(__file__).resolve().parent


def names() -> list[str]:
    """The name of every shipped example (its file name without ``.yaml``), sorted."""
    return sorted(p.stem for p in DIRECTORY.glob("*.yaml"))


def path_of(name: str) -> Path:
    """The file of the shipped example ``name`` (``quickstart`` or ``quickstart.yaml``)."""
    stem = name[:-len(".yaml")] if name.endswith(".yaml") else name
    if stem not in names():
        raise KeyError(stem)
    return DIRECTORY / f"{stem}.yaml"


def summary(name: str) -> str:
    """The first line of the example's header comment (what it runs), ``...`` where it goes on."""
    for line in path_of(name).read_text().splitlines():
        text = line.lstrip("#").strip()
        if line.startswith("#") and text:
            return text if text.endswith(".") else f"{text} ..."
    return ""
