"""Every public name of the package is documented, and the stub declares it."""

from __future__ import annotations

import ast
import inspect
import pathlib
import typing

import tutelage

STUB = pathlib.Path(__file__).resolve().parents[1] / "tutelage" / "_tutelage.pyi"


def public_members(obj: object) -> list[tuple[str, object]]:
    return [
        (name, member)
        for name, member in inspect.getmembers(obj)
        if not name.startswith("_") and (callable(member) or isinstance(member, property)
                                         or type(member).__name__ == "getset_descriptor")
    ]


def test_every_public_name_has_a_docstring() -> None:
    missing = []
    for name in tutelage.__all__:
        obj = getattr(tutelage, name)
        # Constants and type aliases (`Feedback`): documented in the module's docstring.
        if not callable(obj) or typing.get_origin(obj) is not None:
            continue
        if not (obj.__doc__ or "").strip():
            missing.append(name)
        if inspect.isclass(obj) and not issubclass(obj, BaseException):
            for member_name, member in public_members(obj):
                if isinstance(member, obj):  # enum members
                    continue
                if not (getattr(member, "__doc__", None) or "").strip():
                    missing.append(f"{name}.{member_name}")
    assert not missing, f"undocumented: {missing}"


def typing_only(node: ast.stmt) -> bool:
    """A class of the stub that only type checkers see (a `Protocol` or a `TypedDict`): the
    extension has no such object."""
    if not isinstance(node, ast.ClassDef):
        return False
    return any(isinstance(b, ast.Name) and b.id in ("Protocol", "TypedDict") for b in node.bases)


def test_the_stub_declares_every_name_of_the_extension() -> None:
    tree = ast.parse(STUB.read_text())
    declared = {
        node.name
        for node in tree.body
        if isinstance(node, (ast.ClassDef, ast.FunctionDef)) and not typing_only(node)
    } | {
        node.target.id
        for node in tree.body
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
    }
    extension = {name for name in dir(tutelage._tutelage) if not name.startswith("_")}
    assert extension - declared == set(), "names the stub does not declare"
    assert declared - extension == set(), "names the stub declares that do not exist"
