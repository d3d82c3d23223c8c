"""Documented parameters match the signatures (in the manner of python-control's docstrings_test).

For every public function and class of ``aimole_core``, ``scara_task`` and ``sim_scara`` (the
names in each package's ``__all__``, and the public methods of those classes), the numpydoc
``Parameters`` section must name exactly the parameters of the signature, in any order: none
missing, none that the signature does not have. A class documents its constructor in its own
docstring (a dataclass may list its fields under ``Attributes``). A function that takes
parameters must have the section; a method whose docstring is one summary line (an accessor
such as ``AIMOLE.output_of``) may leave it out.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import re

import pytest

PACKAGES = ("aimole_core", "scara_task", "sim_scara")
_SECTION = re.compile(r"^(\s*)([A-Z][A-Za-z ]+)\n\1-{3,}\s*$", re.MULTILINE)
_ENTRY = re.compile(r"^([*A-Za-z_][*A-Za-z0-9_, ]*?)\s*(?::.*)?$")


def _section(doc: str, title: str) -> list[str] | None:
    """The lines of a numpydoc section, or None if the docstring has none."""
    doc = inspect.cleandoc(doc)
    headers = list(_SECTION.finditer(doc))
    for i, header in enumerate(headers):
        if header.group(2).strip() == title:
            end = headers[i + 1].start() if i + 1 < len(headers) else len(doc)
            return doc[header.end():end].splitlines()
    return None


def documented_names(doc: str, title: str = "Parameters") -> set[str] | None:
    """Names listed in a section: unindented ``name : type`` lines (``a, b : type`` too)."""
    lines = _section(doc or "", title)
    if lines is None:
        return None
    names: set[str] = set()
    for line in lines:
        if not line.strip() or line.startswith((" ", "\t")):
            continue
        match = _ENTRY.match(line.strip())
        if match:
            names.update(name.strip().lstrip("*") for name in match.group(1).split(","))
    return names


def signature_names(obj) -> set[str]:
    """Parameters of a callable's signature, without ``self``/``cls``."""
    return {name.lstrip("*") for name in inspect.signature(obj).parameters
            if name not in ("self", "cls")}


def _public_objects():
    for package in PACKAGES:
        module = importlib.import_module(package)
        for name in module.__all__:
            obj = getattr(module, name)
            if inspect.isfunction(obj):
                yield f"{package}.{name}", obj, obj
            elif inspect.isclass(obj) and obj.__doc__ and not issubclass(obj, BaseException):
                if getattr(obj, "_is_protocol", False):
                    continue  # a typing Protocol has no constructor of its own
                yield f"{package}.{name}", obj, obj
                for attr, member in vars(obj).items():
                    if inspect.isfunction(member) and not attr.startswith("_"):
                        yield f"{package}.{name}.{attr}", _documented(obj, attr, member), member


class _Doc:
    """Stands in for an object whose documentation is another's (an override without a
    docstring of its own is documented by the method it overrides, as in numpydoc)."""

    def __init__(self, doc):
        self.__doc__ = doc


def _documented(cls, attr, member):
    if member.__doc__:
        return member
    for base in cls.__mro__[1:]:
        inherited = vars(base).get(attr)
        if inherited is not None and inherited.__doc__:
            return _Doc(inherited.__doc__)
    return member


def _dataclass_attributes(cls) -> set[str] | None:
    """Attributes documented by a dataclass and the dataclasses it extends."""
    found = [documented_names(base.__doc__ or "", "Attributes") for base in cls.__mro__
             if dataclasses.is_dataclass(base)]
    found = [names for names in found if names is not None]
    return set().union(*found) if found else None


CASES = list(_public_objects())


def test_there_is_something_to_check():
    assert len(CASES) > 30


@pytest.mark.parametrize("name,obj,target", CASES, ids=[c[0] for c in CASES])
def test_parameters_section_matches_the_signature(name, obj, target):
    expected = signature_names(target)
    documented = documented_names(obj.__doc__ or "")
    if documented is None and inspect.isclass(obj) and dataclasses.is_dataclass(obj):
        documented = _dataclass_attributes(obj)
    if documented is None:
        one_line_method = "." in name[name.index(".") + 1:] and len(
            inspect.cleandoc(obj.__doc__ or "").splitlines()) == 1
        assert not expected or one_line_method, (
            f"{name} documents no parameters but takes {sorted(expected)}")
        return
    assert documented == expected, (
        f"{name}: undocumented {sorted(expected - documented)}, "
        f"documented but not in the signature {sorted(documented - expected)}")


def test_the_parser_reads_numpydoc_sections():
    doc = """Do it.

    Parameters
    ----------
    a, b : float
        Two numbers.
    *rest
        More.

    Returns
    -------
    float
    """
    assert documented_names(doc) == {"a", "b", "rest"}
    assert documented_names("No sections.") is None
