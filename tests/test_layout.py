"""The package's shape: what the wheel holds, and the old module paths that still import."""

from __future__ import annotations

import importlib
import warnings
from pathlib import Path

import pytest

from rllib_damarl import _moved

tomllib = pytest.importorskip("tomllib")  # Python 3.11+

ROOT = Path(__file__).resolve().parents[1]


def test_the_wheel_lists_every_package_of_the_library_and_no_campaign_code():
    setup = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    on_disk = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "rllib_damarl").rglob("__init__.py")}
    assert set(setup["packages"]) == on_disk | {"rllib_damarl.tuned_examples"}
    assert setup["package-dir"] == {"rllib_damarl.tuned_examples": "tuned_examples"}  # the one copy, mapped
    assert not any(p.startswith("reproduction") for p in setup["packages"])


@pytest.mark.parametrize("old", sorted(_moved.MOVED))
def test_an_old_module_path_warns_and_is_the_new_module(old):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        module = importlib.import_module(old)
    assert module is importlib.import_module(_moved.MOVED[old])
    if old not in _moved.EAGER:
        assert any(issubclass(w.category, DeprecationWarning) and _moved.MOVED[old] in str(w.message) for w in caught)
    import rllib_damarl

    assert callable(rllib_damarl.with_delays)  # the function, not the old module of that name


def test_names_from_the_old_delays_module_still_import():
    from rllib_damarl.delays import AgentDelay, DelayConfig, DelaySpec  # the old rllib_damarl/delays.py's names

    assert DelayConfig.__module__ == AgentDelay.__module__ == DelaySpec.__module__ == "rllib_damarl.delays.config"


def test_a_pickle_that_names_an_old_path_loads():
    import pickle

    from rllib_damarl import RandomDelay

    old = pickle.dumps(RandomDelay(0, 3), protocol=0).replace(  # protocol 0: names as text
        b"rllib_damarl.delays.models", b"rllib_damarl.delay_models"
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        assert pickle.loads(old) == RandomDelay(0, 3)


def test_the_built_wheel_ships_the_tuned_examples_and_no_campaign_code(tmp_path):
    """``pip wheel .`` from this checkout: the package with every top-level tuned example as package
    data (what ``damarl examples`` and ``damarl train NAME`` read after a plain install), no
    ``reproduction`` and no ``benchmarks``."""
    import subprocess
    import sys
    import zipfile

    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(ROOT), "-w", str(tmp_path)],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("rllib_damarl-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    shipped = {Path(n).name for n in names if n.startswith("rllib_damarl/tuned_examples/")}
    assert shipped == {p.name for p in (ROOT / "tuned_examples").glob("*.yaml")}
    assert {n.split("/")[0] for n in names} == {"rllib_damarl", wheel.name.split("-py3")[0] + ".dist-info"}
