"""What a scientist's script does with quadsim, on the Python client: run the report's
APF scenario, read its samples with pyarrow, then a Monte Carlo study whose aggregates
pandas checks.

Usage: python tests/python/scientist.py http://127.0.0.1:8080
Exits non-zero (an AssertionError) if anything a user relies on is missing.
"""

import json
import sys
from pathlib import Path

from quadsim_client import Client

base = sys.argv[1].rstrip("/")
root = Path(__file__).resolve().parents[2]
scenario = json.loads((root / "scenarios" / "report-5-apf-hierarchical.json").read_text())
qs = Client(base)

# Submit and wait (long polls); the client raises unless the run succeeded.
run = qs.run(scenario, timeout_s=120)
assert run.job.outcome == "goal_reached", run.job
metrics = run.metrics
assert metrics["min_clearance_m"] > 0, metrics

# The result as Parquet, read the way pandas/polars users do.
table = run.samples.to_arrow()
for column in ["t_s", "x_m", "y_m", "z_m", "thrust_n", "tau_x_nm", "apf_rep_y", "min_clearance_m"]:
    assert column in table.column_names, column
assert table.num_rows == 5001, table.num_rows
assert table.schema.field("thrust_n").metadata[b"unit"] == b"N"
assert table.schema.field("z_m").metadata[b"unit"] == b"m"
meta = table.schema.metadata
assert meta[b"quadsim.frame"] == b"NED"
assert json.loads(meta[b"quadsim.summary"])["outcome"] == "goal_reached"
assert json.loads(meta[b"quadsim.scenario"])["obstacles"][0]["center_xy_m"] == [8.0, 0.0]
t = table.column("t_s").to_pylist()
assert t[0] == 0.0 and abs(t[-1] - 50.0) < 1e-9
ys = table.column("y_m").to_pylist()
assert min(ys) < -2.5, "the vehicle goes round the cylinder on the -y side"
assert run.samples.to_pandas().attrs["units"]["thrust_n"] == "N"

# The JSON form is columnar, with units.
doc = qs.get_job_result(run.id)
assert doc["units"]["thrust_n"] == "N"
assert len(doc["columns"]["t_s"]) == 5001

# A Monte Carlo study: a grid of two gains, each cell with the same 40 draws of mass
# and start; only summaries kept. Read the aggregates and check them with pandas.
scenario = qs.get_scenario("report-2-hierarchical-high-gains")
scenario["simulation"]["duration_s"] = 2.0
study = qs.batch(
    scenario,
    name="mass and start",
    keep="summary",
    sweep={"controller.kv": [2.0, 8.0]},
    draws={"count": 40, "seed": 7, "method": "latin_hypercube", "parameters": {
        "vehicle.mass_kg": {"type": "normal", "mean": 1.2, "std": 0.2, "low": 0.6, "high": 1.8},
        "initial.position_m": {"type": "uniform", "low": -0.5, "high": 0.5},
    }},
).wait(timeout_s=300)
b = study.job.raw
assert b["counts"]["succeeded"] == 80, b["counts"]
metrics = study.metrics.to_pandas()
assert len(metrics) == 80 and "vehicle.mass_kg" in metrics and "initial.position_m.1" in metrics
assert metrics["vehicle.mass_kg"].between(0.6, 1.8).all()
summary = study.summary.to_pandas()
assert list(summary["controller.kv"]) == [2.0, 8.0], summary
ok = metrics[metrics["outcome"].isin(["completed", "goal_reached"])]
for _, cell in summary.iterrows():
    runs = ok[ok["controller.kv"] == cell["controller.kv"]]["position_error_max_m"]
    assert cell["jobs"] == 40 and cell["successes"] == len(runs), cell
    for stat, value in [("mean", runs.mean()), ("std", runs.std()), ("min", runs.min()), ("max", runs.max()),
                        ("p5", runs.quantile(0.05)), ("p50", runs.quantile(0.5)), ("p95", runs.quantile(0.95))]:
        got = cell[f"position_error_max_m_{stat}"]
        assert abs(got - value) <= 1e-12 * max(1.0, abs(value)), (stat, got, value)
    assert cell["success_rate_ci95_low"] <= cell["success_rate"] <= cell["success_rate_ci95_high"]

print("scientist: 2 passed, 0 failed")
