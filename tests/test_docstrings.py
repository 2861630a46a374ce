"""The package's docstrings: every `>>>` example runs and prints what it shows, and every
public definition has a docstring.

"Public" (as in `test_public_definitions_have_docstrings`): a module-level function or
class whose name does not start with `_`, in a module whose dotted name has no part
starting with `_` (a package's `__init__.py` is the package itself), and the methods of
such a class whose names do not start with `_`. Read from the source (`ast`), so what a
`NamedTuple` or a dataclass generates does not count, and nothing needs importing.
"""

from __future__ import annotations

import ast
import doctest
import importlib
from pathlib import Path

import pytest

import rrr3jax

PACKAGE = Path(rrr3jax.__file__).resolve().parent
OPTIONS = doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS


def _relative_module(path: Path) -> tuple[str, ...]:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return parts[:-1] if parts[-1] == "__init__" else parts


def _module_names() -> list[str]:
    """Dotted names of every module of the package, found on disk (nothing is imported)."""
    names = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = _relative_module(path)
        if parts[-1] != "__main__":
            names.append(".".join(parts))
    return names


MODULES = _module_names()


@pytest.mark.parametrize("name", MODULES)
def test_doctests(name):
    """Every `>>>` example of module `name` (and of its functions, classes and methods)."""
    try:
        module = importlib.import_module(name)
    except ImportError as error:  # an optional dependency that is not installed
        pytest.skip(f"{name} does not import: {error}")
    tests = doctest.DocTestFinder(exclude_empty=True).find(module, name)
    runner = doctest.DocTestRunner(optionflags=OPTIONS)
    report: list[str] = []
    for test in sorted(tests, key=lambda t: t.name):
        runner.run(test, out=report.append)
    results = runner.summarize(verbose=False)
    assert results.failed == 0, "".join(report)


def _missing_docstrings(path: Path, root: Path = PACKAGE.parent) -> list[str]:
    """`file:line name` of each public definition in `path` without a docstring."""
    tree = ast.parse(path.read_text(), filename=str(path))
    where = str(path.relative_to(root))
    missing = []

    def check(node, name):
        if ast.get_docstring(node) is None:
            missing.append(f"{where}:{node.lineno} {name}")

    definitions = (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)
    for node in tree.body:
        if not isinstance(node, definitions) or node.name.startswith("_"):
            continue
        check(node, node.name)
        if isinstance(node, ast.ClassDef):
            for member in node.body:
                if isinstance(member, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    if not member.name.startswith("_"):
                        check(member, f"{node.name}.{member.name}")
    return missing


def _public_sources() -> list[Path]:
    paths = sorted(PACKAGE.rglob("*.py"))
    return [p for p in paths if not any(part.startswith("_") for part in _relative_module(p))]


def test_public_definitions_have_docstrings():
    sources = _public_sources()
    assert len(sources) > 50, f"found only {len(sources)} modules under {PACKAGE}"
    missing = [entry for path in sources for entry in _missing_docstrings(path)]
    assert not missing, f"{len(missing)} public definitions without a docstring:\n" + "\n".join(
        missing
    )


def test_modules_have_docstrings():
    missing = [
        str(path.relative_to(PACKAGE.parent))
        for path in sorted(PACKAGE.rglob("*.py"))
        if ast.get_docstring(ast.parse(path.read_text())) is None
    ]
    assert not missing, "modules without a docstring:\n" + "\n".join(missing)


def test_the_checks_can_fail(tmp_path):
    """The docstring check names what lacks one (and nothing private), and a wrong example
    fails under the same runner options."""
    source = tmp_path / "example.py"
    source.write_text(
        '"""A module."""\n\n\ndef documented():\n    """Yes."""\n\n\n'
        "def bare():\n    pass\n\n\ndef _private():\n    pass\n\n\n"
        "class Thing:\n    def method(self):\n        pass\n\n"
        "    def _helper(self):\n        pass\n"
    )
    missing = _missing_docstrings(source, root=tmp_path)
    assert missing == ["example.py:8 bare", "example.py:16 Thing", "example.py:17 Thing.method"]

    wrong = doctest.DocTestParser().get_doctest(">>> 1 + 1\n3\n", {}, "wrong", None, 0)
    runner = doctest.DocTestRunner(optionflags=OPTIONS)
    runner.run(wrong, out=lambda _: None)
    assert runner.summarize(verbose=False).failed == 1
