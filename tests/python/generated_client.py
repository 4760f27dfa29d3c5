"""A client generated from the committed openapi/openapi.json by openapi-python-client
(with openapi/python-client.yaml), used for every operation of the document against a live
server: what a user of the usual OpenAPI tools gets. The typed models parse every answer,
the Parquet downloads are read by pyarrow, and an operation the script leaves out fails it.

Usage: python tests/python/generated_client.py http://127.0.0.1:8080
"""

import importlib
import io
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pyarrow.parquet as pq

base = sys.argv[1].rstrip("/")
root = Path(__file__).resolve().parents[2]
document = json.loads((root / "openapi" / "openapi.json").read_text())
operations = {o["operationId"] for item in document["paths"].values() for o in item.values()}

out = Path(tempfile.mkdtemp()) / "quadsim_generated"
generator = shutil.which("openapi-python-client", path=str(Path(sys.executable).parent))
assert generator, "openapi-python-client is not installed beside this Python"
done = subprocess.run(
    [generator, "generate", "--path", str(root / "openapi" / "openapi.json"), "--meta", "none",
     "--output-path", str(out), "--config", str(root / "openapi" / "python-client.yaml")],
    capture_output=True, text=True,
)
assert done.returncode == 0, done.stdout + done.stderr
# Every operation and every response is generated: a warning means something was left out.
assert "WARNING" not in done.stdout + done.stderr, done.stdout + done.stderr
sys.path.insert(0, str(out.parent))

gen = importlib.import_module("quadsim_generated")
models = importlib.import_module("quadsim_generated.models")
# A server without keys takes requests with or without a bearer token.
client = gen.AuthenticatedClient(base_url=base, token="unused", timeout=60.0, raise_on_unexpected_status=True)
called = set()


def call(operation, *args, status=200, **kwargs):
    """The operation's sync_detailed; checks the status and returns the parsed body."""
    module = importlib.import_module(f"quadsim_generated.api.default.{operation}")
    r = module.sync_detailed(*args, client=client, **kwargs)
    assert r.status_code == status, (operation, r.status_code, r.content[:500])
    called.add(operation)
    return r


assert call("healthz").parsed.status == "pass"
assert call("readyz").parsed.checks.store == "pass"
assert b"quadsim_jobs" in call("metrics").content
assert json.loads(call("openapi").content)["openapi"] == "3.1.0"
schema = json.loads(call("get_scenario_schema").content)
assert schema["$defs"]["VehicleFile"]["properties"]["mass_kg"]["minimum"] > 0
vehicles = {getattr(v.name, "value", v.name): v.vehicle for v in call("list_vehicles").parsed.vehicles}
assert vehicles["crazyflie2"].mass_kg == 0.03, vehicles
names = [s.name for s in call("list_scenarios").parsed.scenarios]
assert "report-4-geometric" in names
scenario = call("get_scenario", models.GetScenarioName("report-4-geometric")).parsed
assert isinstance(scenario, models.ScenarioFile)
scenario.simulation.duration_s = 1.0
verdict = call("validate_scenario", body=scenario).parsed
assert verdict.valid and verdict.steps == 1000, verdict

# A run: submitted, waited for, its result as JSON and as Parquet, figures and report.
job = call("submit_job", body=scenario, status=202).parsed
assert isinstance(job, models.Job) and job.kind == models.JobKind.RUN
job = call("get_job", job.id, wait=30).parsed
assert job.state == models.JobState.SUCCEEDED, job
assert job.summary.metrics.steps == 1000 and job.summary.outcome == models.Outcome.COMPLETED
columnar = call("get_job_result", job.id).parsed
assert columnar.rows == 101 and columnar.column_order[0] == "t_s", columnar
assert columnar.units["thrust_n"] == "N" and columnar.summary.outcome == models.Outcome.COMPLETED
samples = pq.read_table(io.BytesIO(call("get_job_result_parquet", job.id).parsed.payload.read()))
assert samples.num_rows == 101 and samples.schema.field("thrust_n").metadata[b"unit"] == b"N"
svg = call("get_job_plot", job.id, models.GetJobPlotFile("position_error.svg")).content
assert svg.lstrip().startswith(b"<svg"), svg[:80]
assert b"<html" in call("get_job_report", job.id).content
assert call("cancel_job", job.id).parsed.state == models.JobState.SUCCEEDED
listed = call("list_jobs", kind=models.JobKind.RUN, page_size=5).parsed
assert job.id in [j.id for j in listed.jobs]

# A comparison of the two controllers.
request = models.ComparisonRequest(scenario=scenario)
cmp = call("submit_comparison", body=request, status=202).parsed
cmp = call("get_comparison", cmp.id, wait=30).parsed
assert cmp.state == models.JobState.SUCCEEDED and cmp.controllers == ["hierarchical", "geometric"]
assert {row.metric for row in cmp.table.rows} >= {"position_error_max_m", "control_effort"}
assert json.loads(call("get_comparison_result", cmp.id).content)
both = pq.read_table(io.BytesIO(call("get_comparison_result_parquet", cmp.id).parsed.payload.read()))
assert set(both.column("controller").to_pylist()) == {"hierarchical", "geometric"}
assert call("get_comparison_plot", cmp.id, models.GetComparisonPlotFile("position_error.svg")).content.lstrip().startswith(b"<svg")
assert b"<html" in call("get_comparison_report", cmp.id).content
assert call("cancel_comparison", cmp.id).parsed.state == models.JobState.SUCCEEDED

# A batch: a base with a two-value sweep.
study = models.BatchStudy(
    base=scenario,
    sweep=models.BatchStudySweep.from_dict({"controller.kp": [4.0, 8.0]}),
    keep=models.BatchListKeep.SUMMARY,
)
batch = call("submit_batch", body=study, status=202).parsed
batch = call("get_batch", batch.id, wait=30).parsed
assert batch.state == models.JobState.SUCCEEDED and batch.counts["succeeded"] == 2, batch
assert json.loads(call("get_batch_metrics", batch.id).content)
metrics = pq.read_table(io.BytesIO(call("get_batch_metrics_parquet", batch.id).parsed.payload.read()))
assert metrics.num_rows == 2
assert json.loads(call("get_batch_summary", batch.id).content)
summary = pq.read_table(io.BytesIO(call("get_batch_summary_parquet", batch.id).parsed.payload.read()))
assert summary.num_rows == 2  # one row per grid cell
svg = call("get_batch_plot", batch.id, models.GetBatchPlotFile("position_error_max_m.svg")).content
assert svg.lstrip().startswith(b"<svg")
assert b"<html" in call("get_batch_report", batch.id).content
assert call("cancel_batch", batch.id).parsed.state == models.JobState.SUCCEEDED

# Errors come back as typed problems.
missing = call("get_job", "00000000-0000-0000-0000-000000000000", status=404).parsed
assert isinstance(missing, models.Problem) and missing.status == 404
call("delete_job", job.id, status=204)

left = operations - called
assert not left, f"operations of the document this script does not use: {sorted(left)}"
print(f"generated client: {len(called)} operations used against {base}")
