"""The package stays one a newcomer can read: no module over 500 lines."""

from __future__ import annotations

import pathlib

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parent.parent / "magcal_lite"
MAX_LINES = 500
MODULES = sorted(PACKAGE.rglob("*.py"))


def test_the_package_has_its_modules():
    assert len(MODULES) > 30 and (PACKAGE / "kalman.py") in MODULES


@pytest.mark.parametrize("module", MODULES, ids=[str(m.relative_to(PACKAGE)) for m in MODULES])
def test_no_module_is_over_500_lines(module):
    n = len(module.read_text(encoding="utf-8").splitlines())
    assert n <= MAX_LINES, f"{module.relative_to(PACKAGE)} has {n} lines (at most {MAX_LINES}): split it"
