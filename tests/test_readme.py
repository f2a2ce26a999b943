"""The README's Python examples run as written."""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks():
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_has_examples():
    assert len(python_blocks()) >= 4


@pytest.mark.ray
@pytest.mark.parametrize("index", range(len(python_blocks())))
def test_readme_example_runs(ray_session, index):
    exec(compile(python_blocks()[index], f"README.md[python block {index}]", "exec"), {})
