"""Every parameter of the report's chart writer and Twin section is in its docstring
(numpydoc, parsed by ``tests/docstrings.py``)."""

from __future__ import annotations

import inspect
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent.parent))

from docstrings import check_documented  # noqa: E402

from taguchi_tune.report import svgplot, twin  # noqa: E402


def _callables():
    for module in (svgplot, twin):
        for name in module.__all__:
            obj = getattr(module, name)
            yield name, obj, obj.__doc__ or ""
            if inspect.isclass(obj):
                for member_name, member in vars(obj).items():
                    if not member_name.startswith("_") and inspect.isfunction(member):
                        yield f"{name}.{member_name}", member, member.__doc__ or ""


CASES = list(_callables())


@pytest.mark.parametrize(("name", "obj", "doc"), CASES, ids=[c[0] for c in CASES])
def test_documented(name: str, obj: object, doc: str) -> None:
    check_documented(name, obj, doc)
