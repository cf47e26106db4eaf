"""Every parameter of the public backend and store API is in its docstring's Parameters section
(python-control's habit; parsed by numpydoc, ``tests/docstrings.py``)."""

from __future__ import annotations

import inspect

import pytest
from docstrings import check_documented

import taguchi_tune.backends as backends
from taguchi_tune.backends import registry
from taguchi_tune.campaign import store

OBJECTS = [getattr(backends, name) for name in backends.__all__ if name[0].isupper()
           or callable(getattr(backends, name))]
OBJECTS += [store.CampaignStore, store.StoreReader]
OBJECTS += [getattr(registry, name) for name in registry.__all__]


def public_callables():
    for obj in OBJECTS:
        if inspect.isclass(obj):
            if "__init__" in vars(obj) and not obj.__name__.startswith("_"):
                yield f"{obj.__name__}.__init__", obj.__init__, obj.__doc__ or ""
            for name, member in vars(obj).items():
                if name.startswith("_"):
                    continue
                if isinstance(member, (classmethod, staticmethod)):
                    member = member.__func__
                if inspect.isfunction(member):
                    yield f"{obj.__name__}.{name}", member, member.__doc__ or ""
        elif inspect.isfunction(obj):
            yield obj.__name__, obj, obj.__doc__ or ""


CASES = list(public_callables())


@pytest.mark.parametrize(("name", "func", "doc"), CASES, ids=[c[0] for c in CASES])
def test_documented(name, func, doc):
    check_documented(name, func, doc)
