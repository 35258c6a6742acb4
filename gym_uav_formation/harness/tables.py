"""Result tables ("mean ± std" over seeds) as Markdown and CSV, each with a provenance JSON beside it.

Table I columns follow :mod:`gym_uav_formation.metrics`: the obstacle and UAV distances are the
*mean* nearest distances (``mean_obstacle_distance_m``, ``mean_uav_distance_m``), the quantities
comparable to the paper's Obs. Dist. and UAV Dist. (see the note there); pass other ``columns``
for the episode minima.
"""

from __future__ import annotations

import csv
import dataclasses
import datetime
import json
import platform
import sys
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from gym_uav_formation.metrics import aggregate

__all__ = ["TABLE_I_COLUMNS", "summarize", "table_rows", "markdown_table", "write_table", "write_provenance"]

#: metric key -> column header of the paper's Table I.
TABLE_I_COLUMNS: dict[str, str] = {
    "tracking_error_m": "Tra. Err. (m)",
    "collision_rate_pct": "Col. Rate (%)",
    "mean_obstacle_distance_m": "Obs. Dist. (m)",
    "mean_uav_distance_m": "UAV Dist. (m)",
    "formation_error_pct": "For. Err. (%)",
    "path_ratio": "Path ratio",
    "alive_pct": "Alive at end (%)",
}


def summarize(results: Sequence[Mapping[str, Any]]) -> dict:
    """:func:`~gym_uav_formation.metrics.aggregate` of the ``metrics`` of harness results."""
    return aggregate([r["metrics"] for r in results])


def table_rows(groups: Mapping[str, Sequence[Mapping[str, Any]]], columns: Mapping[str, str] = TABLE_I_COLUMNS) -> list[dict]:
    """One row per group (e.g. controller): ``{"name", "episodes", "seeds", key: {"mean", "std"}}``."""
    rows = []
    for name, results in groups.items():
        agg = summarize(results)
        row: dict[str, Any] = {"name": name, "episodes": len(results), "seeds": [int(r["seed"]) for r in results]}
        for key in columns:
            a = agg.get(key, {"mean": float("nan"), "std": float("nan")})
            row[key] = {"mean": float(a["mean"]), "std": float(a["std"])}
        rows.append(row)
    return rows


def _cell(v: Mapping[str, float], digits: int) -> str:
    m, s = v["mean"], v["std"]
    if not np.isfinite(m):
        return "n/a" if np.isnan(m) else ("∞" if m > 0 else "-∞")
    return f"{m:.{digits}f} ± {s:.{digits}f}" if np.isfinite(s) else f"{m:.{digits}f}"


def markdown_table(rows: Sequence[Mapping[str, Any]], columns: Mapping[str, str] = TABLE_I_COLUMNS,
                   label: str = "controller", digits: int = 3) -> str:
    """A Markdown table: one row per entry of ``rows``, "mean ± std" cells."""
    head = f"| {label} | episodes | " + " | ".join(columns.values()) + " |"
    sep = "|---|---:|" + "---:|" * len(columns)
    body = [f"| {r['name']} | {r['episodes']} | " + " | ".join(_cell(r[k], digits) for k in columns) + " |" for r in rows]
    return "\n".join([head, sep, *body])


def write_table(path: str | Path, sections: Mapping[str, Sequence[Mapping[str, Any]]], config: Any,
                columns: Mapping[str, str] = TABLE_I_COLUMNS, label: str = "controller", section_label: str = "scenario",
                title: str = "") -> dict[str, Path]:
    """Write ``<path>.md``, ``<path>.csv`` and ``<path>.provenance.json``; return the three paths.

    ``sections`` maps a section (e.g. scenario) to its rows (:func:`table_rows`). The CSV has one line
    per row: ``section_label, label, episodes, <key>_mean, <key>_std...``.
    """
    stem = Path(path)
    stem.parent.mkdir(parents=True, exist_ok=True)
    md = [f"# {title}", ""] if title else []
    for section, rows in sections.items():
        md += [f"## {section_label}: {section}", "", markdown_table(rows, columns, label), ""]
    md_path, csv_path = stem.with_suffix(".md"), stem.with_suffix(".csv")
    md_path.write_text("\n".join(md))
    with csv_path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([section_label, label, "episodes"] + [f"{k}_{s}" for k in columns for s in ("mean", "std")])
        for section, rows in sections.items():
            for r in rows:
                w.writerow([section, r["name"], r["episodes"]] + [f"{r[k][s]:.6g}" for k in columns for s in ("mean", "std")])
    prov = write_provenance(stem.with_name(stem.name + ".provenance.json"), config)
    return {"markdown": md_path, "csv": csv_path, "provenance": prov}


def _plain(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return _plain(dataclasses.asdict(obj))
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, (str, int, float, bool)) or obj is None:
        return obj
    return repr(obj)


def _seeds(config: Any) -> list[int]:
    plain = _plain(config)
    items = plain if isinstance(plain, list) else [plain]
    seeds: list[int] = []
    for item in items:
        for s in (item.get("seeds", []) if isinstance(item, dict) else []):
            if s not in seeds:
                seeds.append(s)
    return seeds


def write_provenance(path: str | Path, config: Any, extra: Optional[Mapping[str, Any]] = None) -> Path:
    """JSON record of how a table was made: seeds, package version, the full config, Python and NumPy, date.

    ``config`` is an :class:`~gym_uav_formation.harness.EvalConfig`, a dict, or a list of them.
    """
    import gym_uav_formation

    record = {"seeds": _seeds(config), "gym_uav_formation_version": gym_uav_formation.__version__,
              "config": _plain(config), "python": sys.version.split()[0], "numpy": np.__version__,
              "platform": platform.platform(), "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
              "command": list(sys.argv)}
    if extra:
        record.update(_plain(dict(extra)))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record, indent=1))
    return path
