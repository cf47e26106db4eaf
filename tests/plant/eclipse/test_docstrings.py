"""Every parameter of the public Eclipse API is in its Parameters section, every field of its
dataclasses in Parameters or Attributes (python-control's habit; parsed by numpydoc,
``tests/docstrings.py``)."""

import inspect

import pytest
from docstrings import check_documented

import taguchi_tune.plant.eclipse as eclipse


def _cases():
    for name in eclipse.__all__:
        obj = getattr(eclipse, name)
        if inspect.isfunction(obj):
            yield name, obj, obj.__doc__ or ""
        elif inspect.isclass(obj):
            yield name, obj, obj.__doc__ or ""
            for attr, member in vars(obj).items():
                if not attr.startswith("_") and inspect.isfunction(member):
                    yield f"{name}.{attr}", member, member.__doc__ or ""


CASES = list(_cases())


@pytest.mark.parametrize(("name", "obj", "doc"), CASES, ids=[c[0] for c in CASES])
def test_documented(name, obj, doc):
    check_documented(name, obj, doc)
