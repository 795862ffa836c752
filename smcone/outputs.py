"""Writing a run folder: ``summary.json``, ``trajectory.npz`` (files written whole)."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from .result import SimResult

__all__ = ["prepare_dir", "write_json", "write_trajectory", "atomic_path"]


@contextlib.contextmanager
def atomic_path(path: Path, suffix: str = ""):
    """Yield a temporary path in ``path``'s folder; rename it to ``path`` on success."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix or path.suffix,
                               dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def prepare_dir(out: Path, *, force: bool) -> Path:
    """Create the run folder; refuse an existing non-empty one unless ``force``."""
    out = Path(out)
    if out.exists() and any(out.iterdir()) and not force:
        raise FileExistsError(f"run folder '{out}' exists and is not empty; "
                              f"use --force to overwrite it")
    out.mkdir(parents=True, exist_ok=True)
    return out


def write_json(path: Path, data: dict[str, Any]) -> Path:
    """Write JSON whole (temp file then rename)."""
    with atomic_path(Path(path)) as tmp:
        tmp.write_text(json.dumps(data, indent=2, sort_keys=False, default=_default) + "\n")
    return Path(path)


def _default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def write_trajectory(path: Path, result: SimResult) -> Path:
    """Write ``trajectory.npz`` with the sampled loop and the trigger log."""
    arrays: dict[str, np.ndarray] = {
        "t": result.t, "x": result.x, "u": result.u, "d": result.d, "s": result.s,
        "s_hat": result.s_hat, "s_check": result.s_check, "in_cone": result.in_cone,
        "in_practical_cone": result.in_practical_cone,
        "trigger_times": result.trigger_times, "trigger_rule": result.trigger_rule,
        "trigger_mode": result.trigger_mode, "trigger_bound": result.trigger_bound,
        "trigger_bound_paper": result.trigger_bound_paper,
        "trigger_dwell": result.trigger_dwell,
        "state_names": np.asarray(result.state_names, dtype=str),
    }
    for k, v in result.extras.items():
        if isinstance(v, np.ndarray):
            arrays[f"extra_{k}"] = v
    with atomic_path(Path(path), suffix=".npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)
    return Path(path)
