"""The docstring checks every ``test_docstrings.py`` shares: numpydoc sections, parsed.

A parameter counts as documented when numpydoc's own parser (:mod:`numpydoc.docscrape`, the
reference implementation of the format) finds it in the ``Parameters`` or ``Other Parameters``
section, not when its name merely appears somewhere in the text (a parameter ``y`` would pass
whenever the letter does). A dataclass's fields may be listed under ``Attributes`` instead (they
are the class's attributes as well as its parameters). An entry the parser reads as a parameter
that the signature lacks fails too: it is a stale name, or prose left after the section (which
numpydoc then takes for parameters).
"""

from __future__ import annotations

import dataclasses
import inspect
import warnings
from collections.abc import Callable
from typing import Any

from numpydoc.docscrape import NumpyDocString

__all__ = ["check_documented", "documented"]


def documented(doc: str, sections: tuple[str, ...] = ("Parameters", "Other Parameters")
               ) -> set[str]:
    """The names numpydoc lists in ``sections`` of ``doc`` (``a, b`` entries split, stars off).

    Raises
    ------
    AssertionError
        When numpydoc cannot parse the docstring (it warns: unknown section, bad underline).
    """
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            parsed = NumpyDocString(inspect.cleandoc(doc))
        except Warning as exc:  # numpydoc warns on a malformed docstring
            raise AssertionError(f"numpydoc cannot parse it: {exc}") from None
    names: set[str] = set()
    for section in sections:
        for entry in parsed[section]:
            names.update(part.strip().lstrip("*") for part in entry.name.split(","))
    return names


def _parameters(func: Callable[..., Any]) -> tuple[list[str], bool]:
    signature = inspect.signature(func)
    params = [p for p in signature.parameters if p not in ("self", "cls")]
    open_kwargs = any(p.kind is p.VAR_KEYWORD for p in signature.parameters.values())
    return params, open_kwargs


def check_documented(name: str, obj: object, doc: str) -> None:
    """Assert that ``obj``'s docstring documents its parameters (or a dataclass its fields).

    Parameters
    ----------
    name
        For the message: ``"ExperimentRequest.to_dict"``.
    obj
        A function, or a class (its dataclass fields are checked; others only for a docstring).
    doc
        The docstring that documents ``obj`` (a class's for its ``__init__``).

    A function of one parameter may name it in its summary line instead (``"Run ``request``"``);
    an ``__init__`` or a function of several lists every one in its Parameters section.
    """
    assert doc.strip(), f"{name} has no docstring"
    if inspect.isclass(obj):
        if dataclasses.is_dataclass(obj):
            fields = [f.name for f in dataclasses.fields(obj)]
            listed = documented(doc, ("Parameters", "Other Parameters", "Attributes"))
            missing = [f for f in fields if f not in listed]
            assert not missing, f"{name}: fields not in Parameters or Attributes: {missing}"
        return
    assert callable(obj), name
    params, open_kwargs = _parameters(obj)
    # A class docstring documents its __init__: under Parameters, or, for a dataclass whose
    # fields are its parameters, under Attributes.
    listed = documented(doc, ("Parameters", "Other Parameters", "Attributes")
                        if name.endswith("__init__") else ("Parameters", "Other Parameters"))
    if len(params) > 1 or name.endswith("__init__"):
        missing = [p for p in params if p not in listed]
        assert not missing, f"{name}: parameters not in its Parameters section: {missing}"
    unknown = sorted(listed - set(params))
    if name.endswith("__init__") or open_kwargs:
        return  # a class docstring also documents attributes; **kwargs takes any name
    assert not unknown, f"{name}: Parameters lists names the signature lacks: {unknown}"
