"""Submitted documents → self-contained input folders ("staged" inputs).

A mission (or a route or move request) names its site map, terrain and machine files by path
inside ``--data-root`` or gives them inline. Staging reads every referenced file once, through
:mod:`planner.service.paths` (so nothing outside the data root is ever read), and returns the
document rewritten to point at copies in a folder of its own::

    mission.yaml                 the document (YAML), paths rewritten to the files below
    site/map/<name>.geojson      the site map (inline: site/map/site.geojson)
    site/terrain/<name>.asc|.tif the DEM, with the .prj beside an ESRI ASCII grid
    machines/<k>_<name>.yaml     machine files, with their ``extends`` chains (rewritten)
    points/<name>                a ``points: {file}`` GIS file (a shapefile with its parts)

The staged files go with the job (to a Dask worker too), so a job re-run after a restart plans
exactly what was accepted, and the digest of the files identifies identical submissions.
Inline forms: ``site.map`` a GeoJSON object; ``site.terrain`` ``{esri_ascii: TEXT, prj: WKT}``
or ``{geotiff_base64: B64}``.
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import json
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import yaml

from planner.errors import InputError
from planner.service.paths import PathRefused, confine, read_confined

__all__ = [
    "MISSION_FILE",
    "Staged",
    "StagedSite",
    "digest_of",
    "is_bundled_name",
    "note_ref",
    "parse_document",
    "readable",
    "stage_machine",
    "stage_mission",
    "stage_points",
    "stage_site",
    "stage_site_refs",
    "write_staged",
]

MISSION_FILE = "mission.yaml"
"""The mission document inside a staged folder."""
REFS_FILE = ".refs.json"
"""Staged path → the path as submitted: error messages name the user's files, not ours."""


def note_ref(files: dict[str, bytes], rel: str, original: str) -> None:
    """Record that staged ``rel`` is the submitted ``original`` (in :data:`REFS_FILE`)."""
    refs = json.loads(files.get(REFS_FILE, b"{}"))
    refs[rel] = original
    files[REFS_FILE] = json.dumps(refs, sort_keys=True).encode()


def readable(message: str, folder: Path) -> str:
    """``message`` with the staged files of ``folder`` named as they were submitted (and no
    server-side path left in it)."""
    try:
        refs: dict[str, str] = json.loads((folder / REFS_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        refs = {}
    refs.setdefault(MISSION_FILE, "mission document")
    prefixes = {str(folder), str(folder.resolve())}
    for rel in sorted(refs, key=len, reverse=True):
        for pre in prefixes:
            message = message.replace(f"{pre}/{rel}", refs[rel])
    for pre in sorted(prefixes, key=len, reverse=True):
        message = message.replace(f"{pre}/", "").replace(pre, "")
    return message


@dataclass(frozen=True)
class Staged:
    """Staged inputs.

    Attributes:
        files: relative POSIX path → content (bytes).
        digest: SHA-256 over the sorted paths and contents (hex).
        name: the mission's name ("" when not a mission).
    """

    files: dict[str, bytes]
    digest: str
    name: str = ""


def digest_of(files: Mapping[str, bytes]) -> str:
    """SHA-256 (hex) over the sorted (path, content) pairs."""
    h = hashlib.sha256()
    for k in sorted(files):
        h.update(k.encode())
        h.update(b"\0")
        h.update(hashlib.sha256(files[k]).digest())
    return h.hexdigest()


def parse_document(body: bytes, content_type: str, what: str = "mission document") -> object:
    """JSON (``application/json``) or YAML (anything else), parsed safely. Of unknown shape
    (YAML also holds dates, sets and keys that are not strings): the caller checks it.

    Raises:
        InputError: not UTF-8, a syntax error (with line and column), an empty body.
    """
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{what}: not UTF-8 text", "send the YAML or JSON as UTF-8") from None
    if not text.strip():
        raise InputError(f"{what}: empty body", "send a YAML or JSON document")
    try:
        if "json" in content_type.lower():
            try:
                doc = json.loads(text)
            except json.JSONDecodeError as exc:
                raise InputError(
                    f"{what}: JSON syntax error at line {exc.lineno}, column {exc.colno}: {exc.msg}"
                ) from None
        else:
            try:
                doc = yaml.safe_load(text)
            except yaml.MarkedYAMLError as exc:
                mark = exc.problem_mark
                where = (
                    f"line {mark.line + 1}, column {mark.column + 1}" if mark else "unknown place"
                )
                raise InputError(f"{what}: YAML syntax error at {where}: {exc.problem}") from None
            except yaml.YAMLError as exc:
                raise InputError(f"{what}: YAML error: {type(exc).__name__}") from None
        _check_size(doc, what)
    except RecursionError:
        raise InputError(f"{what}: nested too deeply") from None
    return doc


MAX_NODES = 2_000_000
"""Most values a document may hold once YAML aliases are expanded (a "billion laughs" document
is small as text and huge as data)."""


def _check_size(doc: object, what: str) -> None:
    budget = MAX_NODES
    stack = [doc]
    while stack:
        node = stack.pop()
        budget -= 1
        if budget < 0:
            raise InputError(
                f"{what}: more than {MAX_NODES} values once YAML aliases are expanded",
                "send it without aliases, or smaller",
            )
        if isinstance(node, dict):
            stack.extend(node.values())
            budget -= len(node)
        elif isinstance(node, list):
            stack.extend(node)


_BUNDLED_NAME = re.compile(r"^[A-Za-z0-9_-]{1,100}$")


def is_bundled_name(text: str) -> bool:
    """A machine reference that can only name a bundled model (letters, digits, ``_``, ``-``);
    anything else (a dot, a slash) is a path in the data root."""
    return bool(_BUNDLED_NAME.match(text))


def _name(path: Path) -> str:
    # keep the file's name (the site's name defaults to the map's stem), never a folder
    n = path.name
    return n if n and n not in (".", "..") else "file"


@dataclass(frozen=True)
class StagedSite:
    """Where :func:`stage_site_refs` put a site's files (paths inside the staged folder).

    Attributes:
        map: the site map (None: no map given).
        terrain: the DEM (None: no terrain given).
        vertical_unit: the DEM's declared vertical unit (``terrain: {file, vertical_unit}``).
    """

    map: str | None
    terrain: str | None
    vertical_unit: str | None = None


def stage_site(
    site: object, data_root: Path | None, files: dict[str, bytes], field: str = "site"
) -> dict[object, object]:
    """Stage ``site.map`` and ``site.terrain`` into ``files``; the rewritten ``site`` mapping
    (its other keys as given, for the mission schema to check).

    Raises:
        InputError: not a mapping, a bad inline form; PathRefused: a path refused.
    """
    if not isinstance(site, dict):
        raise InputError(f"{field}: must be a mapping with 'map' (and 'terrain')")
    out: dict[object, object] = dict(site)
    staged = stage_site_refs(site.get("map"), site.get("terrain"), data_root, files, field)
    if staged.map is not None:
        out["map"] = staged.map
    if staged.terrain is not None:
        out["terrain"] = (
            staged.terrain
            if staged.vertical_unit is None
            else {**site["terrain"], "file": staged.terrain}
        )
    return out


def stage_site_refs(
    m: object, t: object, data_root: Path | None, files: dict[str, bytes], field: str = "site"
) -> StagedSite:
    """Stage a site map ``m`` (a path in the data root or a GeoJSON object) and a terrain ``t``
    (a path, or an inline raster: see the module docstring) into ``files``.

    Raises:
        InputError: a bad inline form; PathRefused: a path refused.
    """
    map_rel: str | None = None
    terrain_rel: str | None = None
    vertical_unit: str | None = None
    if isinstance(m, str):
        p, data = read_confined(m, data_root, f"{field}.map")
        rel = f"site/map/{_name(p)}"
        files[rel] = data
        map_rel = rel
        note_ref(files, rel, m)
    elif isinstance(m, dict):
        files["site/map/site.geojson"] = json.dumps(m, sort_keys=True).encode()
        map_rel = "site/map/site.geojson"
    elif m is not None:
        raise InputError(f"{field}.map: give a path in the data root or a GeoJSON object")
    if isinstance(t, str):
        terrain_rel = _stage_dem(t, data_root, files, f"{field}.terrain")
    elif isinstance(t, dict) and isinstance(t.get("file"), str):  # {file, vertical_unit}
        terrain_rel = _stage_dem(t["file"], data_root, files, f"{field}.terrain.file")
        unit = t.get("vertical_unit")
        vertical_unit = unit if isinstance(unit, str) else None
    elif isinstance(t, dict):
        if "esri_ascii" in t:
            files["site/terrain/terrain.asc"] = str(t["esri_ascii"]).encode()
            if t.get("prj"):
                files["site/terrain/terrain.prj"] = str(t["prj"]).encode()
            terrain_rel = "site/terrain/terrain.asc"
        elif "geotiff_base64" in t:
            try:
                raw = base64.b64decode(str(t["geotiff_base64"]), validate=True)
            except (binascii.Error, ValueError):
                raise InputError(f"{field}.terrain.geotiff_base64: not valid base64") from None
            files["site/terrain/terrain.tif"] = raw
            terrain_rel = "site/terrain/terrain.tif"
        else:
            raise InputError(
                f"{field}.terrain: an inline terrain is {{esri_ascii: TEXT, prj: WKT}} or "
                "{geotiff_base64: B64}"
            )
    elif t is not None:
        raise InputError(f"{field}.terrain: give a path in the data root or an inline raster")
    return StagedSite(map_rel, terrain_rel, vertical_unit)


def _stage_dem(t: str, data_root: Path | None, files: dict[str, bytes], field: str) -> str:
    """Stage a DEM file (and the ``.prj`` beside an ESRI ASCII grid); its staged path."""
    p, data = read_confined(t, data_root, field)
    rel = f"site/terrain/{_name(p)}"
    files[rel] = data
    note_ref(files, rel, t)
    prj_text = str(PurePosixPath(t).with_suffix(".prj"))
    if p.suffix.lower() == ".asc":
        # the grid's CRS lives beside it; optional (rasterio then says there is none)
        try:
            pp = confine(prj_text, data_root, f"{field} (.prj)")
        except PathRefused:
            pp = None
        if pp is not None:
            _, prj = read_confined(prj_text, data_root, f"{field} (.prj)")
            files[f"site/terrain/{p.stem}.prj"] = prj
    return rel


_SHAPEFILE_PARTS = (".shx", ".dbf", ".prj", ".cpg")
"""Files a shapefile's ``.shp`` needs beside it (``.shx``, ``.dbf``) or may have."""


def stage_points(spec: object, data_root: Path | None, files: dict[str, bytes]) -> object:
    """Stage a mission's ``points: {file: ...}`` (a shapefile with its parts); inline points
    stay. Returns the staged ``points``.

    Raises:
        PathRefused: a path refused.
    """
    if not (isinstance(spec, dict) and isinstance(spec.get("file"), str)):
        return spec
    f = spec["file"]
    p, data = read_confined(f, data_root, "points.file")
    rel = f"points/{_name(p)}"
    files[rel] = data
    note_ref(files, rel, f)
    if p.suffix.lower() == ".shp":
        for suffix in _SHAPEFILE_PARTS:
            part = str(PurePosixPath(f).with_suffix(suffix))
            try:
                confine(part, data_root, f"points.file ({suffix})")
            except PathRefused:
                continue  # missing: the reader names what the shapefile lacks
            _, extra = read_confined(part, data_root, f"points.file ({suffix})")
            files[f"points/{p.stem}{suffix}"] = extra
    return {**spec, "file": rel}


def stage_machine(
    ref: str, data_root: Path | None, files: dict[str, bytes], field: str, depth: int = 0
) -> str:
    """Stage a machine reference: a bundled name stays; a model file (and the files its
    ``extends`` chain names) is copied into ``machines/``. Returns the staged reference.

    Raises:
        PathRefused: a path refused; InputError: a model file that is not YAML, a deep chain.
    """
    if is_bundled_name(ref):
        return ref
    if depth > 8:
        raise InputError(f"{field}: too many levels of 'extends'")
    p, data = read_confined(ref, data_root, field)
    doc = parse_document(data, "yaml", f"{field} ({ref})")
    base = doc.get("extends") if isinstance(doc, dict) else None
    if isinstance(doc, dict) and isinstance(base, str) and not is_bundled_name(base):
        root = data_root.resolve() if data_root is not None else None
        parts = PurePosixPath(base.replace("\\", "/")).parts
        if ".." in parts:
            raise PathRefused(f"{field}.extends", base, "'..' is not allowed")
        if not PurePosixPath(base).is_absolute() and root is not None:
            base = str(p.parent.relative_to(root) / base)
        staged = stage_machine(base, data_root, files, f"{field}.extends", depth + 1)
        doc["extends"] = PurePosixPath(staged).name  # staged files sit side by side
        data = yaml.safe_dump(doc, sort_keys=False, allow_unicode=True).encode()
    rel = f"machines/{sum(k.startswith('machines/') for k in files)}_{_name(p)}"
    files[rel] = data
    note_ref(files, rel, ref)
    return rel


def stage_mission(body: bytes, content_type: str, data_root: Path | None) -> Staged:
    """Parse a submitted mission and stage it (see the module docstring).

    Raises:
        InputError: bad YAML/JSON, not a mapping, a bad inline form; PathRefused: a path refused.
    """
    doc = parse_document(body, content_type)
    if not isinstance(doc, dict):
        raise InputError("mission document: must be a mapping at the top level")
    files: dict[str, bytes] = {}
    if "site" in doc:
        doc["site"] = stage_site(doc["site"], data_root, files)
    if "points" in doc:
        doc["points"] = stage_points(doc["points"], data_root, files)
    machines = doc.get("machines")
    if isinstance(machines, dict):
        machines = dict(machines)
        for k in ("vehicle", "arm"):
            ref = machines.get(k)
            if isinstance(ref, str):  # anything else is left for the mission schema to refuse
                machines[k] = stage_machine(ref, data_root, files, f"machines.{k}")
        doc["machines"] = machines
    files[MISSION_FILE] = yaml.safe_dump(doc, sort_keys=False, allow_unicode=True).encode()
    # identical documents: the same data, whatever the key order, comments or layout
    canonical = json.dumps(doc, sort_keys=True, default=str, ensure_ascii=False).encode()
    # (the names the files were submitted under do not change the plan)
    data = {k: v for k, v in files.items() if k != REFS_FILE}
    digest = digest_of({**data, MISSION_FILE: canonical})
    name = doc.get("name")
    return Staged(files, digest, str(name) if isinstance(name, str) else "")


def write_staged(files: Mapping[str, bytes], folder: Path) -> Path:
    """Write staged files under ``folder`` (created); refuses names that would leave it."""
    folder.mkdir(parents=True, exist_ok=True)
    root = folder.resolve()
    for rel, data in files.items():
        target = (root / rel).resolve()
        if not target.is_relative_to(root) or ".." in PurePosixPath(rel).parts:
            raise InputError(f"staged file name {rel!r} leaves its folder")
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(target.name + ".part")
        tmp.write_bytes(data)
        tmp.replace(target)
    return folder
