"""conf/ and migrations/ ship inside the wheel and are found relative to the package."""

import subprocess
import sys
import zipfile

from conftest import REPO


def test_wheel_carries_conf_and_migrations_and_finds_them(tmp_path):
    wheel_dir = tmp_path / "wheel"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps",
                    "--no-build-isolation", "-w", str(wheel_dir), str(REPO)], check=True,
                   capture_output=True)
    (wheel,) = wheel_dir.glob("pogo_cli-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "pogo_cli/conf/config.yaml" in names
    assert "pogo_cli/conf/model/reference.yaml" in names
    assert "pogo_cli/migrations/env.py" in names
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target",
                    str(target), str(wheel)], check=True, capture_output=True)
    # Run from an unrelated directory: nothing may be looked up from the cwd.
    code = ("import pogo_cli.resources as r, pogo_cli.config.loader as c; "
            "print(r.config_dir()); print(r.migrations_dir()); "
            "print(c.compose(['model=paper_table'])['model']['gravity'])")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, check=True, env={"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin"})
    conf, migrations, gravity = out.stdout.split()
    assert conf == str(target / "pogo_cli" / "conf")
    assert migrations == str(target / "pogo_cli" / "migrations")
    assert gravity == "9.81"
