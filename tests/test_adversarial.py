"""The adversarial set (tests/adversarial/, written by generate.py there): every bad mission
file gives exit 2 from both ``check`` and ``plan``, one line naming the file at fault and the
field, no traceback, and no output folder."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from planner.cli.main import app
from planner.data import missions_dir

HERE = Path(__file__).resolve().parent
ADV = HERE / "adversarial"
CASES: dict[str, dict[str, str]] = json.loads((ADV / "cases.json").read_text(encoding="utf-8"))
RUNNER = CliRunner()
SITES = missions_dir() / "sites"


def _run(args: list[str]) -> Any:
    return RUNNER.invoke(app, args, catch_exceptions=True)


def test_the_set_is_large_enough() -> None:
    assert len(CASES) >= 47
    missing = [name for name in CASES if not (ADV / name).is_file()]
    assert not missing, "run python tests/adversarial/generate.py"


def _check_refusal(res: Any, name: str, case: dict[str, str]) -> None:
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    assert res.exit_code == 2, f"{name}: exit {res.exit_code}\n{res.output}"
    err = res.stderr.strip()
    assert "Traceback" not in res.output and "internal error" not in err, err
    assert len(err.splitlines()) == 1, f"{name}: not one line:\n{err}"
    assert case["names_file"] in err, f"{name}: the file is not named: {err}"
    field = case["field"]
    if field:
        assert field in err, f"{name}: the field {field!r} is not named: {err}"
        # the field path once (not "base.lon_deg: base.lon_deg: ...")
        assert err.count(f"{field}: {field}") == 0, err


@pytest.mark.parametrize("name", sorted(CASES))
def test_check_and_plan_refuse(name: str, tmp_path: Path) -> None:
    case = CASES[name]
    # each file refers to the bundled site as sites/...: run it beside a link to them
    mission = tmp_path / name
    shutil.copyfile(ADV / name, mission)
    (tmp_path / "sites").symlink_to(SITES, target_is_directory=True)
    _check_refusal(_run(["check", str(mission)]), name, case)
    out = tmp_path / "out"
    res = _run(["plan", str(mission), "--out", str(out), "--workers", "1"])
    _check_refusal(res, name, case)
    assert not out.exists(), f"{name}: an output folder was written on exit 2"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([name, "sites"])


def test_a_bom_file_still_works(tmp_path: Path) -> None:
    """A UTF-8 byte-order mark (Windows editors write one) is accepted, in both modes."""
    from adversarial.generate import base, dump  # tests/ is on sys.path under pytest

    for mode in ("onboard_auger", "trailer_ablation"):
        data = base(mode)
        data["site"]["map"] = str(SITES / Path(data["site"]["map"]).name)
        p = tmp_path / f"bom_{mode}.yaml"
        p.write_bytes(b"\xef\xbb\xbf" + dump(data).encode("utf-8"))
        res = _run(["check", str(p)])
        assert res.exit_code == 0, res.output
        assert f"valid {mode} mission" in res.stdout


def test_no_case_is_a_copy_of_another() -> None:
    texts = {}
    for name in CASES:
        texts.setdefault((ADV / name).read_bytes(), []).append(name)
    assert not [names for names in texts.values() if len(names) > 1]
