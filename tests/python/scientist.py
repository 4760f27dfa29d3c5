"""What a scientist's script does with quadsim: submit the report's APF scenario,
wait for it, download the Parquet result, and read it with pyarrow.

Usage: python tests/python/scientist.py http://127.0.0.1:8080
Exits non-zero (an AssertionError) if anything a user relies on is missing.
"""

import io
import json
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import requests

base = sys.argv[1].rstrip("/")
root = Path(__file__).resolve().parents[2]
scenario = json.loads((root / "scenarios" / "report-5-apf-hierarchical.json").read_text())

# Submit, then poll the status monitor (the Location header) until it is finished.
r = requests.post(f"{base}/v1/jobs", json=scenario, timeout=30)
assert r.status_code == 202, r.text
job_url = base + r.headers["Location"]
deadline = time.time() + 120
while True:
    job = requests.get(job_url, params={"wait": 10}, timeout=30).json()
    if job["state"] in ("succeeded", "failed", "cancelled"):
        break
    assert time.time() < deadline, job
assert job["state"] == "succeeded", job
assert job["outcome"] == "goal_reached", job
metrics = job["summary"]["metrics"]
assert metrics["min_clearance_m"] > 0, metrics

# The result as Parquet, read the way pandas/polars users do.
r = requests.get(f"{job_url}/result", headers={"Accept": "application/vnd.apache.parquet"}, timeout=30)
assert r.status_code == 200, r.text
assert r.headers["Content-Type"] == "application/vnd.apache.parquet"
table = pq.read_table(io.BytesIO(r.content))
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

# The JSON form is columnar, with units.
doc = requests.get(f"{job_url}/result", params={"format": "json"}, timeout=30).json()
assert doc["units"]["thrust_n"] == "N"
assert len(doc["columns"]["t_s"]) == 5001

# A Monte Carlo study: a grid of two gains, each cell with the same 40 draws of mass
# and start; only summaries kept. Read the aggregates and check them with pandas.
import pandas as pd

base_url = base
scenario = requests.get(f"{base_url}/v1/scenarios/report-2-hierarchical-high-gains", timeout=30).json()
scenario["simulation"]["duration_s"] = 2.0
study = {
    "name": "mass and start",
    "base": scenario,
    "keep": "summary",
    "sweep": {"controller.kv": [2.0, 8.0]},
    "draws": {"count": 40, "seed": 7, "method": "latin_hypercube", "parameters": {
        "vehicle.mass_kg": {"type": "normal", "mean": 1.2, "std": 0.2, "low": 0.6, "high": 1.8},
        "initial.position_m": {"type": "uniform", "low": -0.5, "high": 0.5},
    }},
}
r = requests.post(f"{base_url}/v1/batches", json=study, timeout=60)
assert r.status_code == 202, r.text
batch_url = base_url + r.headers["Location"]
deadline = time.time() + 300
while True:
    b = requests.get(batch_url, params={"wait": 10}, timeout=30).json()
    if b["state"] in ("succeeded", "failed", "cancelled"):
        break
    assert time.time() < deadline, b["counts"]
assert b["counts"]["succeeded"] == 80, b["counts"]
metrics = pd.read_parquet(io.BytesIO(requests.get(f"{batch_url}/metrics", params={"format": "parquet"}, timeout=30).content))
assert len(metrics) == 80 and "vehicle.mass_kg" in metrics and "initial.position_m.1" in metrics
assert metrics["vehicle.mass_kg"].between(0.6, 1.8).all()
summary = pd.read_parquet(io.BytesIO(requests.get(f"{batch_url}/summary", params={"format": "parquet"}, timeout=30).content))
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
