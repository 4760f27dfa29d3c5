"""A study run in shards reads as one dataset: two `quadsim batch --shard K/2` parts of
the metrics table opened with pyarrow.dataset, polars and DuckDB give the whole study's
rows, typed as the whole run types them (DuckDB finds the units in `quadsim.units`), and
`quadsim batch merge` gives the whole run's summary.

Usage: python tests/python/shards_dataset.py PATH/TO/quadsim
"""

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import duckdb
import polars as pl
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq

quadsim = sys.argv[1]
root = Path(__file__).resolve().parents[2]
base = json.loads((root / "scenarios" / "report-2-hierarchical-high-gains.json").read_text())
base["simulation"]["duration_s"] = 1.0
study = {
    "base": base,
    "keep": "summary",
    "sweep": {"controller.kp": [[4.0, 4.0, 4.0], [16.0, 16.0, 16.0]]},
    "draws": {"count": 6, "seed": 2, "parameters": {"vehicle.mass_kg": {"type": "uniform", "low": 0.5, "high": 1.5, "relative": "scale"}}},
}
with tempfile.TemporaryDirectory() as d:
    d = Path(d)
    (d / "study.json").write_text(json.dumps(study))
    run = lambda *a: subprocess.run([quadsim, "batch", *map(str, a)], check=True, capture_output=True)
    run(d / "study.json", "--metrics", d / "whole.parquet", "--summary", d / "whole-summary.parquet")
    (d / "parts").mkdir()
    for k in range(2):
        run(d / "study.json", "--shard", f"{k}/2", "--metrics", d / "parts" / f"part-{k}.parquet")
    parts = ds.dataset(d / "parts", format="parquet").to_table()
    whole = pq.read_table(d / "whole.parquet")
    assert parts.num_rows == whole.num_rows == 12, (parts.num_rows, whole.num_rows)
    assert parts.schema.field("draw").type == pa.int64(), parts.schema
    assert parts.schema.field("vehicle.mass_kg").metadata[b"unit"] == b"kg"
    order = lambda t: t.sort_by([("controller.kp", "ascending"), ("draw", "ascending")]).drop_columns(["job_id"])
    assert order(parts).equals(order(whole)), "the parts hold the whole study's rows"
    glob = str(d / "parts" / "*.parquet")
    lazy = pl.scan_parquet(glob).collect()
    assert lazy.height == 12 and lazy.schema["draw"] == pl.Int64, lazy.schema
    assert sorted(lazy["vehicle.mass_kg"].to_list()) == sorted(whole.column("vehicle.mass_kg").to_pylist())
    ok = duckdb.sql(f"SELECT count(*), sum(steps), count(DISTINCT \"controller.kp\") FROM read_parquet('{glob}')").fetchall()[0]
    assert ok[0] == 12 and ok[2] == 2, ok
    assert ok[1] == sum(x for x in whole.column("steps").to_pylist() if x is not None), ok
    # The units for readers that keep no field metadata, as the README reads them.
    kv = duckdb.sql(f"SELECT decode(value) FROM parquet_kv_metadata('{d / 'whole.parquet'}') WHERE decode(key) = 'quadsim.units'").fetchall()
    units = json.loads(kv[0][0])
    assert units["vehicle.mass_kg"] == "kg" and units["position_error_max_m"] == "m" and "draw" not in units, units
    run("merge", *sorted((d / "parts").iterdir()), "--summary", d / "merged-summary.parquet")
    assert pq.read_table(d / "merged-summary.parquet").equals(pq.read_table(d / "whole-summary.parquet"))
print("shards: 12 rows in 2 parts read as one dataset (pyarrow, polars, DuckDB, with the units from quadsim.units); the merged summary is the whole run's")
