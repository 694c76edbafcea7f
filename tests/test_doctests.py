"""The docstring examples of the installed package, run as tests (as fluids runs its doctests).

Collected from the ``burden`` package itself rather than from the source folders, so that each
module is imported once, under its installed name.
"""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import burden.model
import burden.service

PACKAGES = (burden.model, burden.service)


def _examples():
    finder = doctest.DocTestFinder(exclude_empty=True)
    for package in PACKAGES:
        for info in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
            if info.name.endswith(".migrations") or ".migrations." in info.name:
                continue  # Alembic's env.py runs migrations when imported
            module = importlib.import_module(info.name)
            for test in finder.find(module):
                if test.examples:
                    yield pytest.param(test, id=test.name)


@pytest.mark.parametrize("test", list(_examples()))
def test_docstring_example(test: doctest.DocTest):
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    report: list[str] = []
    failed, attempted = runner.run(test, out=report.append)
    assert attempted > 0
    assert failed == 0, "".join(report)
