"""The wheel holds every package of the source tree.

``pyproject.toml`` lists the packages by hand (``qft_cli`` is the ``cli/`` folder renamed), so a new
sub-package that is not listed would be missing from a non-editable install (``pip install .``,
the README's CI job) while every test, run from the repository root, still imported it.
"""

from __future__ import annotations

import ast
import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _listed() -> set[str]:
    # the one `packages = [...]` line of [tool.setuptools] (tomllib is Python >= 3.11; we support 3.10)
    text = (ROOT / "pyproject.toml").read_text()
    m = re.search(r"^packages = (\[.*?\])$", text, re.M)
    assert m, "pyproject.toml: no `packages = [...]` line"
    return set(ast.literal_eval(m.group(1)))


def test_every_qft_package_is_listed():
    tree = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "qft").rglob("__init__.py")
            if "__pycache__" not in p.parts}
    missing = sorted(tree - _listed())
    assert not missing, f"add {missing} to [tool.setuptools] packages in pyproject.toml"


def test_listed_packages_exist():
    mapping = {"qft_cli": "cli"}
    for name in _listed():
        top, *rest = name.split(".")
        folder = ROOT / mapping.get(top, top) / pathlib.Path(*rest) if rest else ROOT / mapping.get(top, top)
        assert (folder / "__init__.py").is_file(), name
