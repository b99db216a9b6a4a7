"""The package works outside its repository: a wheel built from the tracked files, installed
into a fresh virtual environment, plans the bundled example from another working directory.

The fresh environment gets the wheel only (``--no-deps``); the heavy dependencies (pinocchio,
OMPL, casadi ...) are reached through a ``.pth`` line naming this interpreter's
site-packages, after the environment's own, so the installed ``planner`` is the wheel's and
never this checkout (nor an editable install of it).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _copy_sources(dest: Path) -> None:
    """The files git tracks (and new ones it does not ignore), as a clean clone has them."""
    try:
        listed = subprocess.run(
            ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
            cwd=ROOT,
            check=True,
            capture_output=True,
        ).stdout.decode()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("needs git to list the package's files")
    for rel in filter(None, listed.split("\0")):
        src = ROOT / rel
        if not src.exists() and not src.is_symlink():
            continue  # deleted in the work tree, not yet in git
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        if src.is_symlink():
            target.symlink_to(os.readlink(src))
        else:
            shutil.copy2(src, target)


def _share_dependencies(site: Path) -> None:
    """Make this interpreter's packages importable in the fresh environment, after its own.

    The ``.pth`` files there run too (some packages, pinocchio's among them, add their folders
    that way), except an editable install's, which would bring a checkout back.
    """
    shared = sorted({sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]})
    # "_" sorts before letters: this file runs first, so the others can import their helpers
    (site / "_shared_deps.pth").write_text("\n".join(shared) + "\n", encoding="utf-8")
    for folder in map(Path, shared):
        for pth in folder.glob("*.pth"):
            if not pth.name.startswith("__editable__") and not (site / pth.name).exists():
                shutil.copyfile(pth, site / pth.name)


def _run(cmd: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    res = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, f"{' '.join(cmd)}\n{res.stdout}\n{res.stderr}"
    return res


def test_wheel_installs_and_plans_the_bundled_example(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PLANNER_MODELS_DIR")}
    src = tmp_path / "src"
    _copy_sources(src)
    wheels = tmp_path / "wheels"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(src)],
         tmp_path, env)  # fmt: skip
    (wheel,) = wheels.glob("planner-*.whl")

    fresh = tmp_path / "venv"
    venv.EnvBuilder(with_pip=False).create(fresh)
    py = fresh / "bin" / "python"
    site = Path(
        _run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
             tmp_path, env).stdout.strip()
    )  # fmt: skip
    # the wheel alone, unpacked by this interpreter's pip into the fresh environment;
    # --ignore-installed: without it pip first uninstalls the checkout's own (editable) planner
    # from the environment running the tests, --prefix or not
    _run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "--ignore-installed",
          "-q", "--prefix", str(fresh), str(wheel)], tmp_path, env)  # fmt: skip
    _share_dependencies(site)

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    probe = (
        "import json, planner, planner.data as d\n"
        "print(json.dumps({'pkg': planner.__file__, 'auger': str(d.example_mission('auger_3x3')),"
        " 'trailer': str(d.example_mission('trailer_ablation')),"
        " 'mounts': str(d.config_file('arm_mounts.yaml')), 'models': str(d.models_dir())}))"
    )
    where = json.loads(_run([str(py), "-c", probe], elsewhere, env).stdout)
    for key, path in where.items():
        p = Path(path)
        assert p.is_relative_to(fresh), (key, path)  # the installed copy, not the checkout
        assert p.exists() and not p.is_symlink(), (key, path)
    assert sorted(p.stem for p in Path(where["models"]).glob("*.yaml")) == [
        "auger_arm",
        "guide_vehicle",
        "trailer_arm",
    ]

    cli = [str(py), "-m", "planner.cli.main"]
    # the auger example: its DEM, the bundled auger arm and its mounting in config/
    check = _run([*cli, "check", where["auger"]], elsewhere, env)
    assert "valid onboard_auger mission" in check.stdout
    # the trailer example planned in full (routes, arm moves, ablation) from another folder
    _run([*cli, "plan", where["trailer"], "--out", "out", "--no-report"], elsewhere, env)
    plan = json.loads((elsewhere / "out" / "plan.json").read_text(encoding="utf-8"))
    assert plan["feasible"] and plan["verified"] and len(plan["samples"]) == 4
