"""The roadmap's edge memo: shared with the processes forked after the build, kept on disk by
content address (planner.routing.roadmap_cache), and never changing a route."""

from __future__ import annotations

import multiprocessing as mp
from pathlib import Path

import numpy as np
import pytest

from planner.machines import load_vehicle
from planner.machines.loader import repo_root
from planner.machines.schema import VehicleModel
from planner.routing import SiteContext, load_site, prepare_site
from planner.routing.examples import sampled_legs
from planner.routing.ompl_planner import ClearanceMap, OmplCarPlanner
from planner.routing.roadmap import Roadmap
from planner.routing.roadmap_cache import load_memo, memo_path, save_memo
from planner.routing.speed import speed_limits

SITES = repo_root() / "missions" / "sites"


@pytest.fixture(scope="module")
def vehicle() -> VehicleModel:
    return load_vehicle("guide_vehicle")


@pytest.fixture(scope="module")
def ctx() -> SiteContext:
    return prepare_site(
        load_site(SITES / "hanford_200w.geojson"), terrain_path=SITES / "hanford_200w_dem.asc"
    )


def _planner(
    ctx: SiteContext,
    vehicle: VehicleModel,
    towing: bool = False,
    margin_m: float = 0.5,
    clearance: ClearanceMap | None = None,
) -> OmplCarPlanner:
    return OmplCarPlanner(
        ctx.site,
        ctx.terrain,
        vehicle,
        speed_limits(vehicle, 0.0, towing),
        towing,
        ctx.clearance if clearance is None else clearance,
        margin_m,
        ctx.site.station_xy_m,
        vehicle.comms.radio_range_m.v,
    )


def _known(rm: Roadmap) -> int:
    return int(np.count_nonzero(~np.isnan(rm.memo_cost_s) | (rm.memo_valid != 0)))


def test_a_kept_memo_gives_the_same_routes_without_pricing(
    ctx: SiteContext, vehicle: VehicleModel, tmp_path: Path
) -> None:
    planner = _planner(ctx, vehicle)
    legs = sampled_legs(planner, 4, 5)
    cold = Roadmap.build(planner)
    assert cold.memo_key and load_memo(cold, tmp_path) == 0  # nothing kept yet
    first = [cold.query(planner, a, b) for a, b in legs]
    assert save_memo(cold, tmp_path)
    assert not save_memo(cold, tmp_path)  # nothing new: not written again
    warm = Roadmap.build(planner)
    assert warm.memo_key == cold.memo_key
    assert load_memo(warm, tmp_path) == _known(cold) > 0
    again = [warm.query(planner, a, b) for a, b in legs]
    assert warm.counts[1] == 0 and warm.counts[2] == 0  # no edge checked or priced again
    for x, y in zip(first, again, strict=True):
        assert x is not None and y is not None
        assert x.waypoints == y.waypoints and x.cost == y.cost


def test_other_settings_are_another_memo(ctx: SiteContext, vehicle: VehicleModel) -> None:
    base = Roadmap.build(_planner(ctx, vehicle)).memo_key
    assert Roadmap.build(_planner(ctx, vehicle)).memo_key == base
    assert Roadmap.build(_planner(ctx, vehicle, margin_m=0.8)).memo_key != base
    assert Roadmap.build(_planner(ctx, vehicle, towing=True)).memo_key != base
    geom = vehicle.geometry
    wider = geom.model_copy(update={"width_m": geom.width_m.model_copy(update={"value": 1.2})})
    other = vehicle.model_copy(update={"geometry": wider})
    assert Roadmap.build(_planner(ctx, other)).memo_key != base


def test_a_field_built_without_the_cache_keeps_no_memo(
    ctx: SiteContext, vehicle: VehicleModel, tmp_path: Path
) -> None:
    cm = ctx.clearance
    bare = ClearanceMap(cm.x0_m, cm.y0_m, cm.cell_m, cm.clear_m, cm.hazard_s_per_m)
    rm = Roadmap.build(_planner(ctx, vehicle, clearance=bare))
    assert rm.memo_key == "" and memo_path(rm, tmp_path) is None
    assert not save_memo(rm, tmp_path) and load_memo(rm, tmp_path) == 0


def test_a_broken_or_foreign_file_is_ignored(
    ctx: SiteContext, vehicle: VehicleModel, tmp_path: Path
) -> None:
    planner = _planner(ctx, vehicle)
    a, b = sampled_legs(planner, 1, 9)[0]
    rm = Roadmap.build(planner)
    path = memo_path(rm, tmp_path)
    assert path is not None
    path.parent.mkdir(parents=True)
    path.write_bytes(b"not a memo")
    assert load_memo(rm, tmp_path) == 0
    slots = rm.memo_cost_s.size
    np.savez(path, slot=np.array([slots + 5]), cost_s=np.array([1.0]), valid=np.array([1], np.int8))
    assert load_memo(rm, tmp_path) == 0 and _known(rm) == 0  # an out-of-range slot: none taken
    fresh = Roadmap.build(planner).query(planner, a, b)
    got = rm.query(planner, a, b)
    assert fresh is not None and got is not None and fresh.waypoints == got.waypoints
    assert save_memo(rm, tmp_path) and load_memo(Roadmap.build(planner), tmp_path) == _known(rm)


def _query_in_child(rm: Roadmap, planner: OmplCarPlanner, leg: tuple[object, ...]) -> None:
    a, b = leg
    rm.query(planner, a, b)  # type: ignore[arg-type]


@pytest.mark.skipif("fork" not in mp.get_all_start_methods(), reason="needs fork")
def test_what_a_forked_worker_prices_the_parent_sees(
    ctx: SiteContext, vehicle: VehicleModel
) -> None:
    planner = _planner(ctx, vehicle)
    leg = sampled_legs(planner, 1, 11)[0]
    rm = Roadmap.build(planner)
    proc = mp.get_context("fork").Process(target=_query_in_child, args=(rm, planner, leg))
    proc.start()
    proc.join(120)
    assert proc.exitcode == 0
    assert _known(rm) > 0 and rm.counts[2] == 0  # priced in the child, seen here
    got = rm.query(planner, *leg)
    fresh = Roadmap.build(planner).query(planner, *leg)
    assert got is not None and fresh is not None
    assert got.waypoints == fresh.waypoints and got.cost == fresh.cost
    assert rm.counts[2] == 0  # nothing left to price here


def test_a_mission_plans_the_same_with_a_cold_or_kept_memo(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from planner.mission import load_mission, plan_mission

    monkeypatch.setenv("PLANNER_CACHE_DIR", str(tmp_path))
    m = load_mission(repo_root() / "missions" / "auger_3x3.yaml", {"planning.verify": False})
    cold = plan_mission(m, workers=2)  # the workers price edges into the shared memo
    kept = list((tmp_path / "roadmap").glob("*.npz"))
    assert len(kept) == 1  # what they priced, saved by this process
    warm = plan_mission(m, workers=1)
    assert warm.total_duration_s == cold.total_duration_s
    for a, b in zip(cold.legs, warm.legs, strict=True):
        assert (a.from_id, a.to_id, a.duration_s) == (b.from_id, b.to_id, b.duration_s)
        np.testing.assert_array_equal(a.path_xy_m, b.path_xy_m)
    assert any(leg.route is not None and leg.route.stopped_by == "roadmap" for leg in warm.legs)
