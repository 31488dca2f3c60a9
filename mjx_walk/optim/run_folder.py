"""The run-folder conventions every ``train-*`` command shares (interface.md): ``config.json``
is written first, and ``--resume`` refuses a folder whose config or seed differ."""

from __future__ import annotations

import copy
import csv
import io
import json
from pathlib import Path

from mjx_walk import policy_io


def merge(base: dict, over: dict) -> dict:
    """``base`` with ``over`` laid on top, recursively for nested dicts (deep copies)."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def write_config(out: str | Path, cfg: dict, seed: int, resume: bool) -> Path:
    """Create ``out`` and write ``out/config.json`` (``{"config", "seed"}``) atomically; with
    ``resume`` an existing one must hold the same config and seed (ValueError otherwise).
    Returns the resolved folder."""
    out = Path(out).resolve()
    cfg_path = out / "config.json"
    if resume and cfg_path.exists():
        saved = json.loads(cfg_path.read_text())
        if saved["config"] != json.loads(json.dumps(cfg)) or saved["seed"] != seed:
            raise ValueError(f"--resume: config/seed differ from {cfg_path}")
    out.mkdir(parents=True, exist_ok=True)
    policy_io.atomic_write_text(cfg_path, json.dumps({"config": cfg, "seed": seed}, indent=1))
    return out


def write_metrics_csv(path: str | Path, rows: list[dict], fields: list[str] | None = None) -> None:
    """Write ``metrics.csv`` atomically: a header of ``fields`` and one line per row (keys of a
    row outside ``fields`` are left out). Without ``fields`` the columns are the first row's keys
    (a row with other keys is an error) and no rows write an empty file."""
    buf = io.StringIO()
    names = list(fields) if fields is not None else (list(rows[0]) if rows else None)
    if names is not None:
        w = csv.DictWriter(buf, fieldnames=names,
                           extrasaction="ignore" if fields is not None else "raise")
        w.writeheader()
        w.writerows(rows)
    policy_io.atomic_write_text(path, buf.getvalue())
