"""Every Python block of the README runs as written (in order, one namespace, like a session)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BLOCKS = re.findall(r"^```python\n(.*?)^```", (ROOT / "README.md").read_text(),
                    flags=re.S | re.M)


def test_the_readme_has_python_blocks():
    assert len(BLOCKS) >= 4


def test_every_python_block_runs(tmp_path, monkeypatch):
    # the blocks use paths relative to the repository (scenarios/) and write files (cyl.h5)
    for name in ("scenarios", "assets"):
        (tmp_path / name).symlink_to(ROOT / name)
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "readme"}
    for i, block in enumerate(BLOCKS):
        try:
            exec(compile(block, f"README.md python block {i + 1}", "exec"), namespace)
        except Exception as exc:  # name the block in the failure
            pytest.fail(f"README python block {i + 1} fails: {type(exc).__name__}: {exc}\n"
                        f"{block}")
    assert (tmp_path / "cyl.h5").exists()
