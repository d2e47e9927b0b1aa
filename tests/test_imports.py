"""Imports sit at the top of a module; one inside a function says why (issue 26).

A function-level import is there for start-up time (``pogo --help`` imports no numpy, pandas,
pydantic, SQLAlchemy or matplotlib; torch and SB3 only in the workers; matplotlib only when a
figure is drawn) or for a true layering reason, and a comment says which: on the import's own
line, or above its group of imports (the nearest line above that group that is not an import is
a ``#`` comment). Imports under ``if TYPE_CHECKING:`` are annotations and need none.
"""

from __future__ import annotations

import ast
import io
import tokenize
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "pogo_cli"


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _function_imports(tree: ast.AST) -> list[ast.Import | ast.ImportFrom]:
    """Import statements anywhere inside a def (nested defs and classes too), not under TYPE_CHECKING."""
    found = []

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                for other in child.orelse:
                    visit_one(other, in_function)
                continue
            visit_one(child, in_function)

    def visit_one(node: ast.AST, in_function: bool) -> None:
        if in_function and isinstance(node, (ast.Import, ast.ImportFrom)):
            found.append(node)
        visit(node, in_function or isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)))

    visit(tree, False)
    return found


def _uncommented(path: Path, root: Path = PACKAGE.parent) -> list[str]:
    """``file:line import`` for each function-level import of ``path`` that no comment explains."""
    source = path.read_text(encoding="utf-8")
    tree = ast.parse(source, filename=str(path))
    lines = source.splitlines()
    comments = {token.start[0] for token in tokenize.generate_tokens(io.StringIO(source).readline)
                if token.type == tokenize.COMMENT}
    import_lines = {n for node in ast.walk(tree) if isinstance(node, (ast.Import, ast.ImportFrom))
                    for n in range(node.lineno, (node.end_lineno or node.lineno) + 1)}
    name = path.relative_to(root).as_posix()
    out = []
    for node in _function_imports(tree):
        end = node.end_lineno or node.lineno
        if comments.intersection(range(node.lineno, end + 1)):  # on the import's own line(s)
            continue
        above = node.lineno - 1
        while True:  # the rest of its group: imports, and the blank lines between its sections
            if above in import_lines:
                above -= 1
                continue
            blank = above
            while blank >= 1 and not lines[blank - 1].strip():
                blank -= 1
            if blank == above or blank not in import_lines:
                break
            above = blank
        if above in comments and above not in import_lines:  # a comment line above the group
            continue
        out.append(f"{name}:{node.lineno} {ast.unparse(node)}")
    return out


def test_the_rule_on_a_small_module(tmp_path):
    path = tmp_path / "m.py"
    path.write_text(
        "from typing import TYPE_CHECKING\n"
        "import os\n"
        "def a():\n"
        "    # numpy only here: the reason covers its group, its sections too\n"
        "    import math\n"
        "\n"
        "    import numpy\n"
        "def b():\n"
        "    import json  # json only here: a reason on its line\n"
        "def c():\n"
        "    x = 1\n"
        "    import csv\n"
        "def d():\n"
        "    # a reason above a blank line explains nothing below it\n"
        "\n"
        "    import re\n"
        "def e():\n"
        "    if TYPE_CHECKING:\n"
        "        import decimal\n"
        "    def inner():\n"
        "        import fractions\n"
        "class K:\n"
        "    def m(self):\n"
        "        s = '# not a comment'\n"
        "        import shlex\n"
        "    def n(self):\n"
        "        x = 1  # a comment ending a line of code is not above the import\n"
        "        from os import (\n"
        "            path,  # but one inside the import is on its lines\n"
        "        )\n")
    assert _uncommented(path, tmp_path) == ["m.py:12 import csv", "m.py:16 import re",
                                            "m.py:21 import fractions", "m.py:25 import shlex"]


def test_every_function_level_import_says_why():
    offenders = [line for path in sorted(PACKAGE.rglob("*.py")) for line in _uncommented(path)]
    assert not offenders, (
        f"{len(offenders)} function-level imports with no comment saying why they are not at the module "
        "top; move each to the top, or say why (start-up time: `pogo --help` and what each command may "
        "import, tests/test_startup.py; torch and SB3 only in the workers; matplotlib only when a figure "
        "is drawn; a layer) on its line or on the comment line above its group:\n" + "\n".join(offenders))
