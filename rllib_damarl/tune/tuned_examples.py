"""The tuned examples, YAML files in RLlib's old format, one per paper experiment: the top-level
``tuned_examples/`` of a checkout (shipped in the wheel), found by name (``damarl train quickstart``)
or listed (``damarl examples``)."""

from __future__ import annotations

from pathlib import Path

_ROOT = Path(__file__).resolve().parents[2]  # a checkout's root, or site-packages
# In a checkout the examples are its top-level tuned_examples/; a wheel ships them as the package data
# rllib_damarl/tuned_examples/ (pyproject maps the one directory into the package).
DIRECTORY = (
    _ROOT / "tuned_examples"
    if (_ROOT / "pyproject.toml").is_file() and (_ROOT / "tuned_examples").is_dir()
    else _ROOT / "rllib_damarl" / "tuned_examples"
)


def names() -> list[str]:
    """The name of every shipped example (its file name without ``.yaml``), sorted."""
    return sorted(p.stem for p in DIRECTORY.glob("*.yaml"))


def path_of(name: str) -> Path:
    """The file of the shipped example ``name`` (``quickstart`` or ``quickstart.yaml``)."""
    stem = name[: -len(".yaml")] if name.endswith(".yaml") else name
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
