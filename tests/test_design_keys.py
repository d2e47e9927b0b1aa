"""Design variables come from the space (issue 26, part 6): outside the physics, no module of
pogo names the rod's design keys ``spring_k`` or ``zeta``. The physics defines them once
(physics.params.ROD_DESIGN, with their units and targets); every other layer asks the space
for its variables, or ROD_DESIGN for the rod's two (the store's rod columns, the 2-D sweeps, the
paper's tables, a controller's fixed design).

Exempt, as the issue states: ``physics/``, the ``conf/`` presets and the migrations (neither
is under pogo_cli), and the command line's contract in cli/: the lines that spell ``pogo
simulate``'s ``--spring-k``/``--zeta`` options, and the help's example commands (``pogo ...``),
which show what a user types (those options, the conf/ keys ``model.spring_k``, the frozen
views' columns)."""

from __future__ import annotations

import re
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "pogo_cli"
KEYS = re.compile(r"\b(spring_k|zeta)\b")
#: A line of the command-line contract: the options' own spelling, or an example command in the help.
CONTRACT = re.compile(r"--spring-k|--zeta|^\s*pogo\s")


def offenders(package: Path = PACKAGE) -> list[str]:
    found = []
    for path in sorted(package.rglob("*.py")):
        relative = path.relative_to(package).as_posix()
        if relative.startswith("physics/"):
            continue
        for number, line in enumerate(path.read_text().splitlines(), 1):
            if KEYS.search(line) and not (relative.startswith("cli/") and CONTRACT.search(line)):
                found.append(f"{relative}:{number}: {line.strip()}")
    return found


def test_no_module_outside_the_physics_names_the_rods_design_keys():
    found = offenders()
    assert not found, "name the design through the space or physics.params.ROD_DESIGN:\n" + "\n".join(found)


def test_the_check_finds_a_key_in_code_strings_and_prose(tmp_path):
    (tmp_path / "physics").mkdir()
    (tmp_path / "physics" / "params.py").write_text('ROD_DESIGN = ("spring_k", "zeta")\n')
    (tmp_path / "cli").mkdir()
    (tmp_path / "cli" / "simulate.py").write_text('parser.add_argument("--zeta")\nargs.zeta\n'
                                                  '    pogo sql "SELECT spring_k FROM v_episodes"\n')
    (tmp_path / "store.py").write_text('x = row.spring_k\n"""the damping ratio zeta"""\nzetas = 1\n')
    assert offenders(tmp_path) == ["cli/simulate.py:2: args.zeta", "store.py:1: x = row.spring_k",
                                   'store.py:2: """the damping ratio zeta"""']
