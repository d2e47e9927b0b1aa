"""The guides of docs/architecture.md are true: "Add an outcome" followed in a copy of the repository.

The copy (every file git tracks or would track) gets a toy outcome, ``final_velocity`` (the rod's
velocity at the last sample, m/s), by exactly the guide's edits, and then: ``pogo simulate``
prints it, a stored run stores it, every loader that returns outcomes shows it as a column (the
Store's and pogo_cli.data's) or a name (the long forms), ``pogo sql`` reads it through
``v_episode_values``, and the frozen wide views keep their columns, as docs/storage.md says.
The files the edits changed are the guide's product files, neither more nor fewer.

A few designs only, so the kernels run as plain Python (physics.jit): no numba start, no
compilation in the copy.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO

from pogo_cli.physics.outcomes import NAMES, SUM_NAMES
from pogo_cli.physics.params import Design
from pogo_cli.physics.simulator import Simulator

from presets import COMMAND, MODEL

GUIDES = REPO / "docs" / "architecture.md"
#: The toy outcome: name, unit, meaning.
TOY = ("final_velocity", "m/s", "rod velocity xdot at the last sample")


def guide(title: str) -> str:
    """The text of the guide ``### title`` of docs/architecture.md."""
    text = GUIDES.read_text()
    start = text.index(f"\n### {title}\n")
    end = text.find("\n### ", start + 1)
    return text[start:end if end >= 0 else len(text)]


def guide_files(title: str, which: str) -> list[str]:
    """The files a guide lists under ``**<which> files (N):**`` (Product or Test), in order: the
    numbered items up to the next bold line or heading; the count N it states is checked."""
    lines = guide(title).splitlines()
    head = [i for i, line in enumerate(lines) if re.fullmatch(rf"\*\*{which} files \(\d+\):\*\*", line)]
    assert len(head) == 1, f"{title}: no (or more than one) **{which} files (N):** line"
    files = []
    for line in lines[head[0] + 1:]:
        if line.startswith(("**", "#")):
            break
        found = re.match(r"\d+\. `([^`]+)`", line)
        if found:
            files.append(found.group(1))
    stated = int(re.search(r"\((\d+)\)", lines[head[0]]).group(1))
    assert len(files) == stated, (title, which, stated, files)
    return files


def _source_files() -> list[str]:
    """Every file of the working tree git tracks or would track (not ignored), that exists."""
    out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=REPO,
                         capture_output=True, check=True).stdout
    return sorted({name for name in out.decode().split("\0") if name and (REPO / name).is_file()})


def _copy(target: Path) -> dict[str, bytes]:
    """Copy the repository's files to ``target``; their contents by path."""
    contents = {}
    for name in _source_files():
        path = target / name
        path.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / name, path)
        contents[name] = path.read_bytes()
    return contents


def _insert(path: Path, anchor: str, text: str, *, before: str | None = None) -> None:
    """Put ``text`` into ``path`` right after the first ``anchor`` (or before the first ``before``
    that follows it); each must be there."""
    source = path.read_text()
    at = source.index(anchor) + len(anchor)
    if before is not None:
        at = source.index(before, at)
    path.write_text(source[:at] + text + source[at:])


def _after_last_row_line(path: Path, function: str, line: str) -> None:
    """Add ``line`` after the last ``row[i] = ...`` of kernel ``function`` in ``path``: the guide's
    "write it to its column of the row", the column after the registry's last."""
    source = path.read_text()
    start = source.index(f"\ndef {function}(")
    end = min(i for i in (source.find("\n@jit.kernel", start + 1), source.find("\ndef ", start + 1), len(source))
              if i >= 0)
    rows = list(re.finditer(r"^    row\[(\d+)\] = .*\n", source[start:end], re.MULTILINE))
    assert rows and int(rows[-1].group(1)) == len(NAMES) - 1, f"{function}: no row[{len(NAMES) - 1}] line"
    at = start + rows[-1].end()
    path.write_text(source[:at] + line + "\n" + source[at:])


def apply_the_guide(root: Path) -> None:
    """The guide's product edits for the toy outcome, exactly (docs/architecture.md, "Add an outcome")."""
    name, unit, meaning = TOY
    column = len(NAMES)  # appended: the registry's next column
    physics = root / "pogo_cli" / "physics"
    # 1. The registry: (name, unit, meaning), last (it is not never-negative: not in NONNEGATIVE_NAMES).
    _insert(physics / "outcomes.py", "OUTCOMES: tuple[tuple[str, str, str], ...] = (",
            f'\n    ("{name}", "{unit}", "{meaning}"),', before="\n)\n")
    # 2. The design kernel's row: the velocity of the last sample written.
    _after_last_row_line(physics / "simulator.py", "_outcome_row", f"    row[{column}] = out_v[written - 1]")
    # 3. The control episode's row: the rod's last sample, which the episode state carries.
    _after_last_row_line(physics / "rollout.py", "outcome_row", f"    row[{column}] = state[V_END]")
    # 4. The scipy reference the tests compare every outcome with.
    _insert(physics / "scipy_reference.py", "\ndef simulate_converged_outcomes(",
            f'\n    result["{name}"] = float(result["xdot"][-1])', before="\n    return result\n")


def _run(root: Path, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(root), "POGO_DB": str(root / "results" / "pogo.db")}
    env.pop("POGO_DEBUG", None)
    done = subprocess.run([sys.executable, *args], cwd=root, env=env, capture_output=True, text=True,
                          timeout=120)
    if check:
        assert done.returncode == 0, done.stdout + done.stderr
    return done


#: Run in the copy after a short run is stored: what each loader returns of the toy outcome.
LOADERS = """
import json, math, sqlite3, sys
import pogo_cli
from pogo_cli import data
from pogo_cli.store import Store

db, name = sys.argv[1], sys.argv[2]
store = Store.open_existing(db)
found = {"package": pogo_cli.__file__}
def column(frame):
    return [list(frame.columns), [float(v) for v in frame[name]] if name in frame else None]
found["episodes"] = column(store.episodes())
found["learned_designs"] = column(store.learned_designs())
long = store.episode_values(kinds=["outcome"])
found["episode_values"] = [float(v) for v in long[long.name == name].value]
recommended = store.recommendation_frame(store.experiments().id.tolist())
found["recommendation_frame"] = [float(v) for v in recommended[recommended.name == name].value]
store.close()
found["load_episodes"] = column(data.load_episodes(db))
found["load_learned_designs"] = column(data.load_learned_designs(db))
with sqlite3.connect(db) as conn:
    found["views"] = {view: [r[1] for r in conn.execute(f"PRAGMA table_info({view})")]
                      for view in ("episodes", "v_episodes", "v_learned_designs")}
print(json.dumps(found))
"""


@pytest.fixture(scope="module")
def added(tmp_path_factory):
    """(root of the copy with the guide applied, files whose contents changed)."""
    root = tmp_path_factory.mktemp("added") / "pogo"
    before = _copy(root)
    apply_the_guide(root)
    changed = sorted(name for name, content in before.items() if (root / name).read_bytes() != content)
    return root, changed


def test_the_guide_lists_exactly_the_files_its_edits_change(added):
    _, changed = added
    assert changed == sorted(guide_files("Add an outcome", "Product"))


def test_pogo_simulate_prints_the_new_outcome(added):
    root, _ = added
    name = TOY[0]
    out = _run(root, "-m", "pogo_cli.entry", "simulate", "--spring-k", "3600", "--zeta", "0.0075",
               "--format", "csv").stdout
    header, row = out.splitlines()
    values = dict(zip(header.split(","), map(float, row.split(","))))
    # The rod's velocity at its last sample, bit for bit (the same integrator as this checkout's).
    jump = Simulator(MODEL, COMMAND).simulate(Design(3600.0, 0.0075))
    assert header.split(",")[-1] == name and values[name] == float(jump.xdot[-1])
    assert values["max_height"] == pytest.approx(0.11348221, abs=1e-8)  # the others as before
    text = _run(root, "-m", "pogo_cli.entry", "simulate", "--spring-k", "3600", "--zeta", "0.0075").stdout
    assert text.splitlines()[-1].split()[::2] == [name, TOY[1]]
    # The control task's replay writes the column too (physics/rollout.py's row).
    actions = root / "actions.csv"
    actions.write_text("accel\n" + "\n".join(["-63.2"] * 3 + ["63.2"] * 3 + ["0"] * 94) + "\n")
    replay = json.loads(_run(root, "-m", "pogo_cli.entry", "simulate", "--actions", str(actions),
                             "--spring-k", "5760", "--zeta", "0.01", "--format", "json").stdout)
    assert list(replay)[-1] == name and math.isfinite(replay[name])


def test_every_loader_shows_the_new_outcome_without_a_migration(added):
    root, _ = added
    name = TOY[0]
    db = root / "added.db"
    _run(root, "-m", "pogo_cli.entry", "run", "agent=random", "seeds.count=1", "episodes=3", "n_jobs=1",
         "--quiet", "--db", str(db))
    found = json.loads(_run(root, "-c", LOADERS, str(db), name).stdout)
    assert Path(found["package"]).is_relative_to(root)  # the copy's pogo, not this checkout's
    for loader in ("episodes", "learned_designs", "load_episodes", "load_learned_designs"):
        columns, values = found[loader]
        assert columns[-1] == name and values and all(map(math.isfinite, values)), loader
    assert len(found["episode_values"]) == 3 and all(map(math.isfinite, found["episode_values"]))
    assert len(found["recommendation_frame"]) == 1
    # The frozen wide views keep their columns (docs/storage.md): the long form carries it.
    assert all(name not in columns for columns in found["views"].values())
    assert found["views"]["v_episodes"] == found["episodes"][0][:-1]
    out = _run(root, "-m", "pogo_cli.entry", "sql", f"SELECT count(*) AS n FROM v_episode_values "
               f"WHERE kind = 'outcome' AND name = '{name}'", "--db", str(db), "--format", "json").stdout
    assert json.loads(out) == [{"n": 3}]


# -- in this checkout --------------------------------------------------------------------------------


def test_the_loaders_columns_are_the_registrys():
    from pogo_cli.data import EPISODE_COLUMNS
    from pogo_cli.store import EPISODE_OUTCOME_COLUMNS, V_EPISODES_COLUMNS

    assert sorted(EPISODE_OUTCOME_COLUMNS) == sorted(set(NAMES) - {"max_height"})
    assert EPISODE_OUTCOME_COLUMNS[:4] == SUM_NAMES
    assert EPISODE_COLUMNS == list(V_EPISODES_COLUMNS)


def test_the_frames_have_the_frozen_views_columns_first(tmp_path):
    import sqlite3

    from pogo_cli.store import V_EPISODES_COLUMNS, Store

    Store.open(str(tmp_path / "v.db")).close()
    with sqlite3.connect(tmp_path / "v.db") as conn:
        view = [r[1] for r in conn.execute("PRAGMA table_info(v_episodes)")]
    # The view was frozen with release 0.5's outcomes (migration 0007); the frames add any newer one.
    assert list(V_EPISODES_COLUMNS[:len(view)]) == view


@pytest.mark.parametrize("title", ["Add an outcome", "Add a learner", "Add a task"])
def test_each_guide_lists_files_that_exist(title):
    listed = guide_files(title, "Product") + guide_files(title, "Test")
    for name in listed:
        # A file the change creates is written with a placeholder: its folder exists.
        path = REPO / (name.split("<")[0].rsplit("/", 1)[0] if "<" in name else name)
        assert path.exists(), (title, name)
    assert len(set(listed)) == len(listed), title
