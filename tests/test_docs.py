"""The repository stands on its own and its docs site builds.

No tracked file may point outside the repository for a fact (the study's notes it was built
from, or a folder beside the checkout): docs/study.md states those facts instead. The README
is the front page, short; the site (mkdocs-material + mkdocstrings) builds with --strict.
"""

import re
import subprocess
import sys

from conftest import REPO

# Built from pieces so that this file does not match itself.
FORBIDDEN = re.compile("|".join([r"SPEC" + r"\.md", r"DESIGN" + r"\.md", r"\.\./" + "shared",
                                 "/work/" + "shared"]))


def _tracked_files():
    out = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, check=True).stdout
    return [REPO / name for name in out.decode().split("\0") if name]


def test_no_tracked_file_refers_outside_the_repository():
    files = _tracked_files()
    assert len(files) > 100
    hits = []
    for path in files:
        if not path.is_file():
            continue  # deleted in the work tree, not yet committed
        data = path.read_bytes()
        if b"\0" in data:
            continue  # binary (a committed release database)
        for number, line in enumerate(data.decode("utf-8", errors="replace").splitlines(), 1):
            if FORBIDDEN.search(line):
                hits.append(f"{path.relative_to(REPO)}:{number}: {line.strip()}")
    assert hits == []


def test_the_readme_is_a_front_page():
    lines = (REPO / "README.md").read_text().splitlines()
    assert len(lines) <= 250
    assert any(line.startswith("make run") for line in lines[:20])


def test_the_docs_site_builds_strictly(tmp_path):
    # No skip: a missing mkdocs is a failure (it is in the test extra, pyproject.toml).
    result = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(REPO / "mkdocs.yml"),
         "-d", str(tmp_path / "site")],
        cwd=REPO, capture_output=True, text=True, env=_env())
    assert result.returncode == 0, result.stdout + result.stderr
    assert (tmp_path / "site" / "index.html").is_file()
    assert (tmp_path / "site" / "api" / "problem" / "index.html").is_file()


def _env():
    import os

    env = dict(os.environ)
    # mkdocstrings reads the package from the repository (mkdocs.yml: paths: [.]).
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env["NO_MKDOCS_2_WARNING"] = "1"
    return env
