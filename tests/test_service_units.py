"""The service's pieces without a server: path confinement, staging, the guard, the busy pool."""

from __future__ import annotations

import asyncio
import json
import os
from pathlib import Path
from typing import Any

import pytest
import yaml

from planner.errors import InputError
from planner.service.auth import Guard
from planner.service.paths import PathRefused, confine, read_confined
from planner.service.staging import is_bundled_name, stage_machine, stage_mission
from planner.service.workers import Busy, SyncPool, warm_context


@pytest.fixture()
def root(tmp_path: Path) -> Path:
    r = tmp_path / "root"
    (r / "sub").mkdir(parents=True)
    (r / "sub" / "a.geojson").write_text('{"type": "FeatureCollection", "features": []}')
    (tmp_path / "out.txt").write_text("outside")
    (r / "in_link").symlink_to(r / "sub" / "a.geojson")
    (r / "out_link").symlink_to(tmp_path / "out.txt")
    return r


@pytest.mark.parametrize(
    "text",
    ["../out.txt", "sub/../../out.txt", "sub/../sub/a.geojson", "out_link", "", "a\x00b",
     "missing.geojson", "sub\\..\\..\\out.txt"],
)  # fmt: skip
def test_confine_refuses(root: Path, text: str) -> None:
    with pytest.raises(PathRefused):
        confine(text, root, "site.map")


def test_confine_accepts_inside(root: Path) -> None:
    assert confine("sub/a.geojson", root, "f") == (root / "sub" / "a.geojson").resolve()
    assert confine(str(root / "sub" / "a.geojson"), root, "f").name == "a.geojson"
    assert confine("in_link", root, "f").name == "a.geojson"  # a symlink that stays inside
    with pytest.raises(PathRefused, match="outside"):
        confine(str(root.parent / "out.txt"), root, "f")
    with pytest.raises(PathRefused, match="no --data-root"):
        confine("sub/a.geojson", None, "f")
    os.mkfifo(root / "fifo")
    with pytest.raises(PathRefused, match="regular file"):
        read_confined("fifo", root, "f")  # returns at once: a FIFO is never opened


def test_bundled_names() -> None:
    assert is_bundled_name("auger_arm") and is_bundled_name("guide-vehicle")
    for text in ("a.yaml", "x/y", "..", "a.geojson", "", "~root", "a b"):
        assert not is_bundled_name(text)


def test_stage_inline_site_and_terrain(tmp_path: Path) -> None:
    doc = {
        "name": "inline",
        "site": {
            "map": {"type": "FeatureCollection", "features": []},
            "terrain": {"esri_ascii": "ncols 1\n", "prj": "WKT"},
        },
    }
    st = stage_mission(json.dumps(doc).encode(), "application/json", None)
    assert st.files["site/map/site.geojson"].startswith(b"{")
    assert st.files["site/terrain/terrain.prj"] == b"WKT"
    staged = yaml.safe_load(st.files["mission.yaml"])
    assert staged["site"] == {"map": "site/map/site.geojson", "terrain": "site/terrain/terrain.asc"}
    # the same data in another key order is the same document
    doc2 = {"site": doc["site"], "name": "inline"}
    assert stage_mission(yaml.safe_dump(doc2).encode(), "yaml", None).digest == st.digest
    with pytest.raises(InputError, match="geotiff_base64"):
        stage_mission(b"site: {map: {}, terrain: {geotiff_base64: '***'}}", "yaml", None)


def test_stage_model_extends_chain(root: Path) -> None:
    (root / "models").mkdir()
    (root / "models" / "base.yaml").write_text("extends: auger_arm\nname: base\n")
    (root / "models" / "mine.yaml").write_text("extends: base.yaml\nname: mine\n")
    files: dict[str, bytes] = {}
    ref = stage_machine("models/mine.yaml", root, files, "machines.arm")
    mine = yaml.safe_load(files[ref])
    assert mine["name"] == "mine" and mine["extends"] in {Path(k).name for k in files}
    (root / "models" / "evil.yaml").write_text("extends: ../../out.txt\n")
    with pytest.raises(PathRefused):
        stage_machine("models/evil.yaml", root, {}, "machines.arm")
    (root / "models" / "evil2.yaml").write_text(f"extends: {root.parent / 'out.txt'}\n")
    with pytest.raises(PathRefused):
        stage_machine("models/evil2.yaml", root, {}, "machines.arm")


async def _call(app: Any, method: str, path: str, headers: list[tuple[bytes, bytes]],
                chunks: list[bytes]) -> tuple[int, bytes]:  # fmt: skip
    sent: list[dict[str, Any]] = []
    queue = [{"type": "http.request", "body": c, "more_body": i < len(chunks) - 1}
             for i, c in enumerate(chunks)]  # fmt: skip

    async def receive() -> dict[str, Any]:
        return queue.pop(0) if queue else {"type": "http.disconnect"}

    async def send(msg: dict[str, Any]) -> None:
        sent.append(msg)

    scope = {"type": "http", "method": method, "path": path, "headers": headers}
    await app(scope, receive, send)
    return int(sent[0]["status"]), b"".join(m.get("body", b"") for m in sent[1:])


def test_guard() -> None:
    seen: list[bytes] = []

    async def inner(scope: Any, receive: Any, send: Any) -> None:
        msg = await receive()
        seen.append(msg.get("body", b""))
        await send({"type": "http.response.start", "status": 200, "headers": []})
        await send({"type": "http.response.body", "body": b"ok"})

    g = Guard(inner, "s3cret-token-0123456789", max_body_bytes=10)
    ok = [(b"authorization", b"Bearer s3cret-token-0123456789")]
    run = asyncio.run
    assert run(_call(g, "GET", "/v1/jobs", [], [b""]))[0] == 401
    assert run(_call(g, "GET", "/v1/jobs", [(b"authorization", b"Bearer s3cret")], [b""]))[0] == 401
    assert run(_call(g, "GET", "/healthz", [], [b""]))[0] == 200
    assert run(_call(g, "GET", "/v1/jobs", ok, [b""]))[0] == 200
    assert run(_call(g, "POST", "/v1/x", ok, [b"12345", b"67890"]))[0] == 200
    assert seen[-1] == b"1234567890"  # the whole body reaches the app, once
    assert run(_call(g, "POST", "/v1/x", ok, [b"123456", b"789012"]))[0] == 413  # chunked
    status, body = run(_call(g, "POST", "/v1/x", [*ok, (b"content-length", b"11")], [b""]))
    assert status == 413 and b"larger than" in body
    # the body of a refused request is never read
    n = len(seen)
    assert run(_call(g, "POST", "/v1/x", [], [b"x"]))[0] == 401 and len(seen) == n


def test_sync_pool_busy(tmp_path: Path) -> None:
    pool = SyncPool(warm_context(), 1, 0, tmp_path)  # no room at all: answers 429 at once
    try:
        with pytest.raises(Busy):
            asyncio.run(pool.run(os.getpid))
    finally:
        pool.close()


def test_loopback_hosts() -> None:
    from planner.cli.serve_cmd import _is_loopback

    for host in ("127.0.0.1", "127.8.9.1", "::1", "localhost"):
        assert _is_loopback(host)
    for host in ("0.0.0.0", "::", "192.168.1.10", "example.org"):
        assert not _is_loopback(host)
