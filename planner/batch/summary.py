"""``DIR/summary.html``: one self-contained page (PNG figures embedded as base64).

- the feasibility map over two axes (the study's ``summary.x``/``summary.y``, else its first two
  axes): each cell's share of feasible cases (other axes vary inside a cell);
- the distribution of mission times and of samples per hour of the feasible cases;
- which constraint binds where: the most frequent binding constraint per cell;
- counts (per binding constraint with the median samples per hour of its feasible cases), and
  the distinct errors.
"""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from planner.batch.study import Study

__all__ = ["summary_axes", "write_summary"]


def summary_axes(study: Study) -> tuple[str | None, str | None]:
    """The columns on the map's x and y axes (None where the study has too few axes)."""
    cols = [a.column for a in study.axes]
    x = study.summary.x or (cols[0] if cols else None)
    y = study.summary.y or next((c for c in cols if c != x), None)
    return x, y


def _png(fig: Figure) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _coords(series: pd.Series) -> tuple[np.ndarray, list[str] | None]:
    """Numeric plot coordinates of a column; categories get positions and tick labels."""
    num = pd.to_numeric(series, errors="coerce")
    if num.notna().all():
        return num.to_numpy(float), None
    labels = sorted({str(v) for v in series})
    pos = {v: k for k, v in enumerate(labels)}
    return np.array([pos[str(v)] for v in series], float), labels


def _cells(df: pd.DataFrame, x: str, y: str | None) -> pd.DataFrame:
    keys = [x] if y is None else [x, y]
    g = df.assign(_ok=df["feasible"].fillna(False).astype(float)).groupby(keys, sort=False)
    out = g.agg(
        share=("_ok", "mean"),
        n=("_ok", "size"),
        binding=(
            "binding_constraint",
            lambda s: s.dropna().astype(str).mode().iat[0] if s.notna().any() else "error",
        ),
    )
    return out.reset_index()


def _feasibility_map(df: pd.DataFrame, x: str, y: str | None, log: set[str]) -> str:
    cells = _cells(df, x, y)
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    xs, xl = _coords(cells[x])
    ys, yl = (np.zeros(len(cells)), None) if y is None else _coords(cells[y])
    sc = ax.scatter(
        xs, ys, c=cells["share"], cmap="RdYlGn", vmin=0, vmax=1, s=80, marker="s", edgecolors="k"
    )
    fig.colorbar(sc, ax=ax, label="share of cases feasible")
    _label_axes(ax, x, y, xl, yl, log)
    ax.set_title("feasibility")
    return _png(fig)


def _binding_map(df: pd.DataFrame, x: str, y: str | None, log: set[str]) -> str:
    cells = _cells(df, x, y)
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    xs, xl = _coords(cells[x])
    ys, yl = (np.zeros(len(cells)), None) if y is None else _coords(cells[y])
    kinds = sorted(set(cells["binding"].astype(str)))
    cmap = plt.get_cmap("tab10")
    for k, kind in enumerate(kinds):
        m = (cells["binding"].astype(str) == kind).to_numpy()
        ax.scatter(xs[m], ys[m], s=80, marker="s", color=cmap(k % 10), label=kind, edgecolors="k")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), title="binding constraint")
    _label_axes(ax, x, y, xl, yl, log)
    ax.set_title("which constraint binds (most frequent per cell)")
    return _png(fig)


def _label_axes(
    ax: Axes, x: str, y: str | None, xl: list[str] | None, yl: list[str] | None, log: set[str]
) -> None:
    ax.set_xlabel(x)
    if xl is None and x in log:
        ax.set_xscale("log")
    if yl is None and y in log:
        ax.set_yscale("log")
    if xl is not None:
        ax.set_xticks(range(len(xl)), xl, rotation=30, ha="right")
    if y is None:
        ax.set_yticks([])
    else:
        ax.set_ylabel(y)
        if yl is not None:
            ax.set_yticks(range(len(yl)), yl)


def _times(df: pd.DataFrame) -> str | None:
    ok = df[df["feasible"].fillna(False).astype(bool)]["total_duration_s"].dropna()
    ok = ok[np.isfinite(ok)]
    if ok.empty:
        return None
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.hist(ok.to_numpy(float), bins=min(40, max(5, len(ok) // 5)), color="tab:blue")
    ax.set_xlabel("total_duration_s of feasible cases, s")
    ax.set_ylabel("cases")
    ax.set_title(f"mission times: median {ok.median():.4g} s, max {ok.max():.4g} s")
    return _png(fig)


def _rates(df: pd.DataFrame) -> str | None:
    if "samples_per_hour" not in df.columns:  # a results folder from before the column
        return None
    ok = df[df["feasible"].fillna(False).astype(bool)]["samples_per_hour"].dropna()
    ok = ok[np.isfinite(ok)]
    if ok.empty:
        return None
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.hist(ok.to_numpy(float), bins=min(40, max(5, len(ok) // 5)), color="tab:green")
    ax.set_xlabel("samples per hour of feasible cases, 1/h")
    ax.set_ylabel("cases")
    ax.set_title(f"samples per hour: median {ok.median():.3g}, best {ok.max():.3g}")
    return _png(fig)


def _median_rate(df: pd.DataFrame, binding: pd.Series) -> dict[str, str]:
    """Binding constraint -> median samples per hour of its feasible cases, formatted."""
    if "samples_per_hour" not in df.columns:
        return {}
    ok = df["feasible"].fillna(False).astype(bool) & np.isfinite(
        pd.to_numeric(df["samples_per_hour"], errors="coerce").astype(float)
    )
    med = df[ok].groupby(binding[ok])["samples_per_hour"].median()
    return {str(k): f"{float(v):.3g}" for k, v in med.items()}


def write_summary(study: Study, table: pd.DataFrame, path: Path) -> Path:
    """Write the summary page of a results table (see the module docstring)."""
    x, y = summary_axes(study)
    log = {a.column for a in study.axes if a.range is not None and a.range.log}
    n = len(table)
    n_ok = int(table["feasible"].fillna(False).astype(bool).sum())
    n_err = int(table["error"].notna().sum())
    parts = [
        f"<h1>{html.escape(study.name)}</h1>",
        f"<p>{html.escape(study.description)}</p>" if study.description else "",
        f"<p>{n} cases: <b>{n_ok} feasible</b>, {n - n_ok - n_err} infeasible, "
        f"{n_err} failed with an error.</p>",
    ]
    if n and x is not None and x in table.columns:
        parts.append(f'<img src="data:image/png;base64,{_feasibility_map(table, x, y, log)}">')
        parts.append(f'<img src="data:image/png;base64,{_binding_map(table, x, y, log)}">')
    times = _times(table) if n else None
    if times is not None:
        parts.append(f'<img src="data:image/png;base64,{times}">')
    rates = _rates(table) if n else None
    if rates is not None:
        parts.append(f'<img src="data:image/png;base64,{rates}">')
    if n:
        binding = table["binding_constraint"].fillna("(error)")
        counts = binding.value_counts()
        rate = _median_rate(table, binding)
        rows = "".join(
            f"<tr><td>{html.escape(str(k))}</td><td>{v}</td><td>{rate.get(k, '')}</td></tr>"
            for k, v in counts.items()
        )
        parts.append(
            "<h2>Binding constraints</h2><table><tr><th>constraint</th><th>cases</th>"
            f"<th>median samples/h (feasible)</th></tr>{rows}</table>"
        )
    if n_err:
        errs = table["error"].dropna().astype(str).value_counts().head(10)
        rows = "".join(
            f"<tr><td>{v}</td><td><code>{html.escape(k)}</code></td></tr>" for k, v in errs.items()
        )
        parts.append(f"<h2>Errors (most frequent)</h2><table>{rows}</table>")
    page = (
        "<!doctype html><html><head><meta charset='utf-8'>"
        f"<title>{html.escape(study.name)}: batch summary</title>"
        "<style>body{font-family:sans-serif;max-width:1400px;margin:1em auto}"
        "img{margin:4px;border:1px solid #ddd}td{padding:2px 8px;border-bottom:1px solid #eee}"
        "</style></head><body>" + "\n".join(parts) + "</body></html>\n"
    )
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(page, encoding="utf-8")
    tmp.replace(path)
    return path
