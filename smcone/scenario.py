"""Scenario files: load, validate, override, and list the bundled ones.

A scenario is a TOML file (see ``scenarios/``). Top-level keys hold what one changes most
(``strategy``, ``simulator``, ``t_final``, ``dt``, ``x0``); tables hold the plant, the
surfaces, the gains, the trigger parameters, the disturbance, the guards and the MuJoCo
settings. Internally a scenario is a flat mapping of dotted keys (``triggers.n``) to
validated values; :func:`override` accepts ``key=value`` strings with a dotted key, a
top-level key, or a bare key that names exactly one field (``n=30``). Every error names
the field and the expected form.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import tomllib
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from .errors import ScenarioError
from .resources import data_dir
from .simulators import SCENARIO_SIMULATORS

__all__ = ["Scenario", "FIELDS", "load", "override", "bundled", "scenario_dir", "parse_value",
           "resolve", "resolve_key", "to_toml", "is_integer_field", "from_dict"]


def scenario_dir() -> Path:
    """Folder of the bundled scenarios (inside an installed package, or ``scenarios/`` of a
    checkout; see :mod:`smcone.resources`)."""
    return data_dir("scenarios")


# -- field types ---------------------------------------------------------------------------
def _num(key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ScenarioError(f"{key}: expected a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise ScenarioError(f"{key}: expected a finite number, got {v!r}")
    return v


def _pos(key: str, v: Any) -> float:
    v = _num(key, v)
    if v <= 0:
        raise ScenarioError(f"{key}: expected a number > 0, got {v:g}")
    return v


def _nonneg(key: str, v: Any) -> float:
    v = _num(key, v)
    if v < 0:
        raise ScenarioError(f"{key}: expected a number >= 0, got {v:g}")
    return v


def _posint(key: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, int | float) or float(v) != int(v) or v < 1:
        raise ScenarioError(f"{key}: expected a whole number >= 1, got {v!r}")
    return int(v)


def _int(key: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise ScenarioError(f"{key}: expected a whole number, got {v!r}")
    return int(v)


def _str(key: str, v: Any) -> str:
    if not isinstance(v, str):
        raise ScenarioError(f"{key}: expected a string, got {v!r}")
    return v


def _choice(*options: str) -> Callable[[str, Any], str]:
    def check(key: str, v: Any) -> str:
        if v not in options:
            raise ScenarioError(f"{key}: expected one of {list(options)}, got {v!r}")
        return v
    return check


def _vector(key: str, v: Any) -> list[float]:
    if not isinstance(v, list) or not v:
        raise ScenarioError(f"{key}: expected a non-empty list of numbers, got {v!r}")
    return [_num(f"{key}[{i}]", e) for i, e in enumerate(v)]


def _matrix(key: str, v: Any) -> list[list[float]]:
    if not isinstance(v, list) or not v or not all(isinstance(r, list) for r in v):
        raise ScenarioError(f"{key}: expected a list of rows (a list of lists of numbers), "
                            f"got {v!r}")
    rows = [_vector(f"{key}[{i}]", r) for i, r in enumerate(v)]
    if len({len(r) for r in rows}) != 1:
        raise ScenarioError(f"{key}: rows have different lengths {[len(r) for r in rows]}")
    return rows


def _names(key: str, v: Any) -> list[str]:
    if not isinstance(v, list) or not all(isinstance(e, str) for e in v):
        raise ScenarioError(f"{key}: expected a list of strings, got {v!r}")
    return list(v)


def _auto_or_nonneg(key: str, v: Any) -> float | str:
    if v == "auto":
        return v
    return _nonneg(key, v)


def _auto_or_pos(key: str, v: Any) -> float | str:
    if v == "auto":
        return v
    return _pos(key, v)


def _any(key: str, v: Any) -> Any:
    return v


@dataclasses.dataclass(frozen=True)
class Field:
    """One scenario field: parser, default (``None``: required or optional) and help."""

    parse: Callable[[str, Any], Any]
    default: Any
    help: str
    required: bool = False


def _strategy(key: str, v: Any) -> str:
    # The names of smcone.strategy.STRATEGIES, imported when a scenario is validated (not
    # when this module is imported: tests/oracle.py reads scenarios without the controller).
    from .strategy import STRATEGIES

    return _choice(*STRATEGIES)(key, v)


def __getattr__(name: str) -> Any:
    if name == "STRATEGY_NAMES":  # strategy names, in the order of strategy.STRATEGIES
        from .strategy import STRATEGIES

        return tuple(STRATEGIES)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

#: Every field a scenario may set, by dotted key.
FIELDS: dict[str, Field] = {
    "name": Field(_str, "", "scenario name (defaults to the file stem)"),
    "description": Field(_str, "", "free text"),
    "strategy": Field(_strategy, "practical_cone", "control strategy"),
    "simulator": Field(_choice(*SCENARIO_SIMULATORS), "fixed", "simulator"),
    "t_final": Field(_pos, 20.0, "horizon, s"),
    "dt": Field(_pos, 1e-3, "output / integration step (MuJoCo: control period), s"),
    "x0": Field(_vector, None, "initial state in the plant's coordinates", required=True),
    "seed": Field(_int, 0, "seed of every random element (noise disturbance)"),
    "plant.kind": Field(_choice("matrices", "quadrotor_pitch"), "matrices",
                        "'matrices' (A, B given) or 'quadrotor_pitch' (from g, K_m, l, ...)"),
    "plant.A": Field(_matrix, None, "state matrix, n x n (kind = matrices)"),
    "plant.B": Field(_vector, None, "input vector, n (kind = matrices)"),
    "plant.d_max": Field(_nonneg, None, "bound on |d|", required=True),
    "plant.state_names": Field(_names, None, "names of the states"),
    "plant.g": Field(_pos, 9.8, "gravity, m/s^2 (quadrotor_pitch)"),
    "plant.K_m": Field(_pos, 80.0, "thrust per unit actuator state, N (quadrotor_pitch)"),
    "plant.l": Field(_pos, 0.3, "arm length, m (quadrotor_pitch)"),
    "plant.inertia": Field(_pos, 0.6, "pitch inertia, kg m^2 (quadrotor_pitch)"),
    "plant.omega": Field(_pos, 35.0, "actuator bandwidth, rad/s (quadrotor_pitch)"),
    "plant.mass": Field(_pos, 1.0, "mass, kg (quadrotor_pitch, MuJoCo only)"),
    "plant.inertia_roll": Field(_auto_or_pos, "auto", "roll inertia Ixx, kg m^2, or 'auto' "
                                "(the template's ratio to the pitch inertia; MuJoCo only)"),
    "plant.inertia_yaw": Field(_auto_or_pos, "auto", "yaw inertia Izz, kg m^2, or 'auto' "
                               "(the template's ratio to the pitch inertia; MuJoCo only)"),
    "plant.k_yaw": Field(_nonneg, 0.02, "rotor yaw reaction torque per newton of thrust, m "
                         "(MuJoCo only)"),
    "surfaces.c": Field(_vector, None, "sliding surface normal c"),
    "surfaces.c_hat": Field(_vector, None, "cone boundary normal ĉ"),
    "surfaces.c_check": Field(_vector, None, "cone boundary normal č"),
    "gains.k0": Field(_num, 0.0, "law (7): K(x) = k0 + k1 |x|"),
    "gains.k1": Field(_nonneg, 0.0, "law (7): K(x) = k0 + k1 |x|"),
    "gains.K": Field(_any, "k0", "law (21) constant gain, or 'k0' to reuse k0"),
    "triggers.n": Field(_posint, 1, "direction rule threshold θ/(2n)"),
    "triggers.sigma": Field(_nonneg, 0.0, "rule (6) σ"),
    "triggers.beta": Field(_nonneg, 0.0, "rule (6) β"),
    "triggers.nu": Field(_nonneg, 0.0, "rule (23) ν (also the band baseline threshold)"),
    "triggers.delta": Field(_auto_or_nonneg, "auto", "band half-width of D*; 'auto' = ν/|A|"),
    "triggers.mode_switch": Field(_choice("on_entry", "at_trigger", "latch"), "on_entry",
                                  "when the cone algorithms change law"),
    "triggers.combine": Field(_choice("since_last", "same_instant"), "since_last",
                              "practical cone (22) and (23): both fired since the last "
                              "trigger, or both hold at one instant"),
    "triggers.rules": Field(_choice("both", "direction", "size"), "both",
                            "ablation: keep both hybrid rules, or only one"),
    "triggers.band_rule": Field(_choice("size_abs", "error_norm"), "size_abs",
                                "band baseline rule"),
    "triggers.band_threshold": Field(_nonneg, 0.0, "band baseline |e| threshold"),
    "triggers.period": Field(_pos, 0.01, "periodic baseline period, s"),
    "disturbance.kind": Field(_choice("none", "sinusoid", "step", "noise"), "none",
                              "matched disturbance kind"),
    "disturbance.amplitude": Field(_num, 0.0, "sinusoid amplitude"),
    "disturbance.omega": Field(_nonneg, 0.0, "sinusoid angular frequency, rad/s"),
    "disturbance.phase": Field(_num, 0.0, "sinusoid phase, rad (π/2 gives a cosine)"),
    "disturbance.offset": Field(_num, 0.0, "constant offset"),
    "disturbance.time": Field(_nonneg, 0.0, "step time, s"),
    "disturbance.before": Field(_num, 0.0, "step value before"),
    "disturbance.after": Field(_num, 0.0, "step value after"),
    "disturbance.std": Field(_nonneg, 0.0, "noise standard deviation"),
    "disturbance.cutoff": Field(_pos, 5.0, "noise band limit, Hz"),
    "disturbance.clip": Field(_any, "d_max", "noise clip level, or 'd_max'"),
    "guards.min_dwell": Field(_nonneg, 0.0, "minimum time between triggers, s"),
    "guards.max_triggers": Field(_posint, 1_000_000, "trigger cap (Zeno guard)"),
    "guards.zeno_count": Field(_posint, 100, "Zeno guard: this many successive triggers ..."),
    "guards.zeno_span": Field(_pos, 1e-6, "... within this span (s) stop the run as zeno"),
    "guards.divergence_norm": Field(_pos, 1e9, "stop as diverged beyond this |x|"),
    "guards.floor": Field(_num, 0.0, "MuJoCo: stop as crashed below this altitude, m"),
    "guards.max_tilt": Field(_pos, math.pi / 2, "MuJoCo: stop as flipped beyond this |pitch|, "
                             "rad (the state map's validity)"),
    "guards.divergence_ratio": Field(_pos, 1e3, "also stop as diverged beyond this many "
                                     "times max(|x0|, 1) (linear simulators)"),
    "mujoco.model": Field(_str, "", "MJCF: '' or 'quadrotor_pitch' (the planar template), "
                          "'quadrotor' (the free-flying template), or a path relative to "
                          "the scenario file (a user's model, parameters read from it)"),
    "mujoco.timestep": Field(_pos, 2.5e-4, "physics step, s (must divide dt)"),
    "mujoco.z0": Field(_num, 1.0, "initial altitude, m"),
    "mujoco.kp": Field(_nonneg, 16.0, "altitude loop P gain, 1/s^2"),
    "mujoco.kd": Field(_nonneg, 8.0, "altitude loop D gain, 1/s"),
    "mujoco.kp_y": Field(_nonneg, 1.0, "6-DOF lateral loop P gain, 1/s^2"),
    "mujoco.kd_y": Field(_nonneg, 2.0, "6-DOF lateral loop D gain, 1/s"),
    "mujoco.kp_roll": Field(_nonneg, 100.0, "6-DOF roll loop P gain, 1/s^2"),
    "mujoco.kd_roll": Field(_nonneg, 20.0, "6-DOF roll loop D gain, 1/s"),
    "mujoco.kp_yaw": Field(_nonneg, 16.0, "6-DOF yaw loop P gain, 1/s^2"),
    "mujoco.kd_yaw": Field(_nonneg, 8.0, "6-DOF yaw loop D gain, 1/s"),
    "mujoco.y0": Field(_num, 0.0, "6-DOF initial lateral offset across the heading, m"),
    "mujoco.roll0": Field(_num, 0.0, "6-DOF initial roll, rad"),
    "mujoco.yaw0": Field(_num, 0.0, "6-DOF initial yaw (and yaw reference at t = 0), rad"),
    "mujoco.yaw_rate": Field(_num, 0.0, "6-DOF yaw-rate reference, rad/s"),
}

#: The ``plant.*`` fields only one plant kind uses; setting one under the other kind is an
#: error (it would be ignored).
KIND_FIELDS = {
    "matrices": ("plant.A", "plant.B"),
    "quadrotor_pitch": ("plant.g", "plant.K_m", "plant.l", "plant.inertia", "plant.omega",
                        "plant.mass"),
}

_DISTURBANCE_PARAMS = {
    "none": (), "sinusoid": ("amplitude", "omega", "phase", "offset"),
    "step": ("time", "after", "before"), "noise": ("std", "cutoff", "clip"),
}


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A validated scenario: ``values`` maps every dotted key of :data:`FIELDS` to a value.

    ``source`` is the file it came from (None if built in memory); ``overrides`` lists
    the ``key=value`` overrides applied, in order; ``explicit`` holds the dotted keys the
    file or an override set (the rest are defaults).
    """

    values: dict[str, Any]
    source: Path | None = None
    overrides: tuple[str, ...] = ()
    explicit: frozenset[str] = frozenset()

    def __getitem__(self, key: str) -> Any:
        return self.values[key]

    @property
    def name(self) -> str:
        return self.values["name"]

    def table(self, prefix: str) -> dict[str, Any]:
        """Fields under ``prefix.`` without the prefix."""
        p = prefix + "."
        return {k[len(p):]: v for k, v in self.values.items() if k.startswith(p)}

    def disturbance_params(self) -> dict[str, Any]:
        """Parameters of the chosen disturbance kind only."""
        kind = self.values["disturbance.kind"]
        out = {k: self.values[f"disturbance.{k}"] for k in _DISTURBANCE_PARAMS[kind]}
        if kind == "noise":
            out["seed"] = self.values["seed"]
            if out["clip"] == "d_max":
                out["clip"] = self.values["plant.d_max"]
        return out

    def as_nested(self) -> dict[str, Any]:
        """The scenario as nested tables (what ``summary.json`` and the recording store)."""
        out: dict[str, Any] = {}
        for k, v in self.values.items():
            if v is None:
                continue
            parts = k.split(".")
            d = out
            for p in parts[:-1]:
                d = d.setdefault(p, {})
            d[parts[-1]] = v
        return out


def _flatten(data: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in data.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _unknown(key: str) -> ScenarioError:
    close = difflib.get_close_matches(key, list(FIELDS), n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    return ScenarioError(f"unknown scenario field '{key}'{hint} (fields: {', '.join(FIELDS)})")


def _validate(raw: dict[str, Any], name: str) -> dict[str, Any]:
    values: dict[str, Any] = {}
    for key, value in raw.items():
        if key not in FIELDS:
            raise _unknown(key)
        values[key] = FIELDS[key].parse(key, value)
    for key, f in FIELDS.items():
        if key not in values:
            if f.required:
                raise ScenarioError(f"{key}: required field is missing ({f.help})")
            values[key] = f.default
    if not values["name"]:
        values["name"] = name
    kind = values["plant.kind"]
    for other, keys in KIND_FIELDS.items():
        if other != kind:
            for key in keys:
                if key in raw:
                    raise ScenarioError(
                        f"{key}: not used by plant.kind = '{kind}' (it is a field of "
                        f"plant.kind = '{other}'; '{kind}' uses "
                        f"{', '.join(KIND_FIELDS[kind]) or 'no such field'})")
    if kind == "matrices":
        for key in ("plant.A", "plant.B"):
            if values[key] is None:
                raise ScenarioError(f"{key}: required when plant.kind = 'matrices'")
    if values["gains.K"] != "k0":
        values["gains.K"] = _num("gains.K", values["gains.K"])
    clip = values["disturbance.clip"]
    if clip != "d_max":
        values["disturbance.clip"] = _nonneg("disturbance.clip", clip)
    return values


def from_dict(data: dict[str, Any], *, name: str = "scenario",
              source: Path | None = None) -> Scenario:
    """Validate a nested mapping (as read from TOML)."""
    flat = _flatten(data)
    return Scenario(_validate(flat, name), source=source, explicit=frozenset(flat))


def resolve(name_or_path: str | Path) -> Path:
    """A bundled scenario name (``example3``) or a path to a TOML file."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        if not p.exists():
            raise ScenarioError(f"scenario file '{p}' does not exist")
        if p.is_dir():
            raise ScenarioError(f"scenario '{p}' is a folder; expected a .toml file or a "
                                f"bundled name ({', '.join(bundled())})")
        return p
    cand = scenario_dir() / f"{name_or_path}.toml"
    if cand.exists():
        return cand
    raise ScenarioError(f"scenario '{name_or_path}' does not exist; available: "
                        f"{', '.join(bundled())}")


def load(name_or_path: str | Path, overrides: Iterable[str] = ()) -> Scenario:
    """Load, validate and override a scenario."""
    path = resolve(name_or_path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not a UTF-8 text file (byte {exc.start}: "
                            f"{exc.reason}); a scenario is TOML") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot be read: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    scen = from_dict(data, name=path.stem, source=path)
    return override(scen, overrides) if overrides else scen


def bundled() -> list[str]:
    """Names of the bundled scenarios."""
    return sorted(p.stem for p in scenario_dir().glob("*.toml"))


def parse_value(text: str) -> Any:
    """Parse the right-hand side of ``key=value`` as a TOML value, else as a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def resolve_key(key: str) -> str:
    """The dotted field a ``--set`` key names: itself, or the one field with that last part.

    Raises
    ------
    ScenarioError
        Unknown key, or a bare name that several fields end with.
    """
    if key in FIELDS:
        return key
    matches = [k for k in FIELDS if k.split(".")[-1] == key]
    if len(matches) == 1:
        return matches[0]
    if len(matches) > 1:
        raise ScenarioError(f"field '{key}' is ambiguous: use one of {matches}")
    raise _unknown(key)


def override(scen: Scenario, assignments: Iterable[str]) -> Scenario:
    """Apply ``key=value`` overrides (see module docs) and re-validate."""
    # the fields set so far (defaults left out, so a field of the other plant kind that
    # the scenario never set does not count as set)
    raw = {k: v for k, v in scen.values.items()
           if v is not None and not (k in FIELDS and v == FIELDS[k].default)}
    raw["name"] = scen.values["name"]
    applied = list(scen.overrides)
    explicit = set(scen.explicit)
    for a in assignments:
        if "=" not in a:
            raise ScenarioError(f"override '{a}' must have the form key=value")
        key, text = a.split("=", 1)
        key = resolve_key(key.strip())
        raw[key] = parse_value(text.strip())
        applied.append(f"{key}={text.strip()}")
        explicit.add(key)
    return Scenario(_validate(raw, scen.name), source=scen.source, overrides=tuple(applied),
                    explicit=frozenset(explicit))


def is_integer_field(key: str) -> bool:
    """True if the field ``key`` holds a whole number (``triggers.n``, ``seed``, ...)."""
    f = FIELDS.get(key)
    return f is not None and f.parse in (_posint, _int)


def to_toml(v: Any) -> str:
    """A value as TOML text that :func:`parse_value` reads back exactly.

    Raises
    ------
    ScenarioError
        ``v`` is not a bool, number, string or a list of those.
    """
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(to_toml(e) for e in v) + "]"
    raise ScenarioError(f"cannot write {v!r} as a scenario value")
