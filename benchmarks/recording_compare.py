"""Whether two source trees write the same recordings: write a set of runs with each, compare.

    git archive 2be4b8b | tar -x -C /tmp/base
    PYTHONPATH=/tmp/base python benchmarks/recording_compare.py write /tmp/rrd_base
    PYTHONPATH=$PWD      python benchmarks/recording_compare.py write /tmp/rrd_this
    python benchmarks/recording_compare.py compare /tmp/rrd_base /tmp/rrd_this

``write`` writes, with the smcone on PYTHONPATH, the recordings of: the tests' synthetic
linear run (dwell-delayed triggers, non-finite bounds) and its MuJoCo twin (every geom
type), one without triggers, one with ``chunk_rows=700``, ``quadrotor_mujoco`` (20 s),
``quadrotor_6dof`` (3 s), ``example3`` and ``quadrotor_mujoco`` with a 2 ms minimum dwell.
``compare`` decodes each pair with rerun's reader and compares their logical content:
the recording store's application and recording ids; per (entity, static), every
component column and timeline with its field metadata (component descriptors), row ids
dropped, chunks concatenated, rows sorted by time; the blueprint store the same way with
its random ids (view and container UUIDs, 16-byte ids, ``log_time``) masked and rows
sorted. Exit status 0 when every pair is identical.
"""

from __future__ import annotations

import collections
import re
import sys
import warnings
from pathlib import Path

import pyarrow as pa
import rerun as rr

_UUID = re.compile(rb"[0-9a-fA-F]{8}-?[0-9a-fA-F]{4}-?[0-9a-fA-F]{4}-?[0-9a-fA-F]{4}-?"
                   rb"[0-9a-fA-F]{12}")


def write(out: Path) -> None:
    """The recordings of the runs listed in the module docstring, into ``out``."""
    import numpy as np

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    import test_recording as t

    from smcone import recording, scenario
    from smcone.build import run
    from smcone.metrics import summarize

    warnings.simplefilter("ignore")
    out.mkdir(parents=True, exist_ok=True)
    (out / "quad.xml").write_text(t.QUAD_XML)
    res = t.make_result()
    recording.write_recording(res, out / "synthetic.rrd",
                              scenario={"name": "synthetic", "k": [1, 2]},
                              summary={"n": res.n_triggers})
    res = t.make_result(simulator="mujoco", model_path=str(out / "quad.xml"))
    recording.write_recording(res, out / "synthetic_mujoco.rrd", scenario={"name": "quad"})
    recording.write_recording(t.make_result(n_triggers=0), out / "no_triggers.rrd")
    recording.write_recording(t.make_result(t_final=3.0, n_triggers=300), out / "chunked.rrd",
                              chunk_rows=700)
    for name, sets in (("quadrotor_mujoco", []), ("quadrotor_6dof", ["t_final=3"]),
                       ("example3", []),
                       ("quadrotor_mujoco", ["guards.min_dwell=0.002", "t_final=5"])):
        sc = scenario.load(name, sets)
        r, _ = run(sc)
        tag = "_".join([name, *(s.replace("=", "") for s in sets)])
        recording.write_recording(r, out / f"{tag}.rrd", scenario=sc.as_nested(),
                                  summary=summarize(r, scenario=sc.name),
                                  model_path=r.extras.get("model_path"))
        print(f"{tag}: {r.n_triggers} triggers, {int(np.sum(r.trigger_dwell))} delayed by dwell")


def _tables(path: Path, blueprint: bool) -> dict[tuple[str, bool], pa.Table]:
    """(entity, static) -> its rows from every chunk, row ids dropped, sorted by time."""
    reader = rr.chunk.RrdReader(path)
    groups: dict[tuple[str, bool], list[pa.Table]] = collections.defaultdict(list)
    for store in reader.blueprints() if blueprint else reader.recordings():
        for chunk in reader.stream(store=store):
            batch = chunk.to_record_batch()
            keep = [i for i, n in enumerate(batch.schema.names)
                    if "RowId" not in n and not (blueprint and n in ("log_time", "log_tick"))]
            schema = pa.schema([batch.schema.field(i) for i in keep])  # drops the chunk id
            groups[(chunk.entity_path, chunk.is_static)].append(
                pa.Table.from_arrays([batch.column(i) for i in keep], schema=schema))
    out = {}
    for key, parts in groups.items():
        table = pa.concat_tables(parts, promote_options="default")
        table = table.select(sorted(table.column_names))
        index = [n for n in table.column_names if n in ("sim_time", "blueprint")]
        out[key] = table.sort_by([(n, "ascending") for n in index]) if index else table
    return out


def _fields(table: pa.Table) -> list[tuple[str, str, list]]:
    return [(f.name, str(f.type), sorted((f.metadata or {}).items())) for f in table.schema]


def _blueprint(tables: dict[tuple[str, bool], pa.Table]) -> collections.Counter:
    """The blueprint's tables as a multiset of texts with every id masked."""
    out: collections.Counter = collections.Counter()
    for (entity, static), table in tables.items():
        data = table.to_pydict()
        for f in table.schema:  # ids stored as 16 bytes
            if "uint8 not null>[16]" in str(f.type):
                data[f.name] = ["ID" if v is not None else None for v in data[f.name]]
        rows = sorted(repr(r) for r in zip(*data.values(), strict=True)) if data else []
        out[_UUID.sub(b"ID", repr((entity, static, _fields(table), rows)).encode())] += 1
    return out


def compare(a: Path, b: Path) -> bool:
    """Print and return whether ``a`` and ``b`` hold the same logical content."""
    ids = [[(s.application_id, s.recording_id) for s in rr.chunk.RrdReader(p).recordings()]
           for p in (a, b)]
    ok = ids[0] == ids[1]
    ta, tb = _tables(a, False), _tables(b, False)
    if set(ta) != set(tb):
        ok = False
        print(f"  entities in one only: {sorted(set(ta) ^ set(tb))}")
    same = 0
    for key in sorted(set(ta) & set(tb)):
        if _fields(ta[key]) == _fields(tb[key]) and ta[key].equals(tb[key]):
            same += 1
        else:
            ok = False
            print(f"  differs: {key}")
    ba, bb = _blueprint(_tables(a, True)), _blueprint(_tables(b, True))
    ok &= ba == bb
    print(f"{a.name}: ids {'same' if ids[0] == ids[1] else 'DIFFER'}; {same}/"
          f"{len(set(ta) | set(tb))} (entity, static) tables identical, "
          f"{sum(t.num_rows for t in ta.values())} rows; blueprint "
          f"{'identical' if ba == bb else 'DIFFERS'} modulo ids ({sum(ba.values())} tables)"
          f" -> {'IDENTICAL' if ok else 'DIFFERENT'}")
    return ok


def main() -> None:
    if len(sys.argv) == 3 and sys.argv[1] == "write":
        write(Path(sys.argv[2]))
    elif len(sys.argv) == 4 and sys.argv[1] == "compare":
        da, db = Path(sys.argv[2]), Path(sys.argv[3])
        files = sorted(p.name for p in da.glob("*.rrd"))
        if not files or files != sorted(p.name for p in db.glob("*.rrd")):
            sys.exit(f"different or no .rrd files in {da} and {db}")
        results = [compare(da / f, db / f) for f in files]
        sys.exit(0 if all(results) else 1)
    else:
        sys.exit(__doc__)


if __name__ == "__main__":
    main()
