"""Regenerate the golden plans: ``python tests/golden/regenerate.py`` (from anywhere).

Plans every bundled mission with the code of this checkout and writes its plan.json here as
``<mission>.plan.json``. Run it only when a change of the plans is intended (a new drilling
model, a new dwell), and say why in the commit.

The route search is given the schema's largest wall-time budget (:data:`OVERRIDES`), so that the
iteration cap alone ends it and the plan does not depend on the machine's load (the bundled
missions leave the budget at its default, which a loaded machine can reach).
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
MISSIONS = ("auger_3x3", "trailer_ablation")
"""The bundled missions under golden test (``missions/<name>.yaml``)."""
OVERRIDES: dict[str, object] = {"planning.route_time_budget_s": 120.0}
"""Applied to every golden mission (see the module docstring)."""


def golden_plan(name: str, out_dir: Path) -> Path:
    """Plan bundled mission ``name`` with :data:`OVERRIDES` into ``out_dir`` (no report);
    returns its plan.json."""
    from planner.mission import load_mission, plan_mission, write_outputs

    mission = load_mission(ROOT / "missions" / f"{name}.yaml", OVERRIDES)
    write_outputs(plan_mission(mission), out_dir, report=False)
    return out_dir / "plan.json"


def main() -> int:
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    for name in MISSIONS:
        with tempfile.TemporaryDirectory(prefix="golden-") as tmp:
            plan_json = golden_plan(name, Path(tmp) / name)
            shutil.copyfile(plan_json, HERE / f"{name}.plan.json")
        print(f"wrote {HERE / f'{name}.plan.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
