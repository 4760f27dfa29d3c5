"""What a notebook user holds: rich displays of runs, comparisons, studies, tables and
figures; handles made from an id; the side-by-side metrics as a frame; problems that a
traceback shows; units that survive into polars and any other Parquet reader; and a
progress display that writes lines where it cannot rewrite one."""

from __future__ import annotations

import io
import json

import pytest

from quadsim_client import Comparison, Figure, Progress, ProblemError, Run, Study, read_units
from quadsim_client.models import Job


def test_a_problem_shows_every_pointer_in_its_message(qs, short):
    bad = json.loads(json.dumps(short))
    bad["vehicle"]["mass_kg"] = -1.2
    bad["simulation"]["dt_s"] = -0.1
    with pytest.raises(ProblemError) as e:
        qs.submit_job(bad)
    text = str(e.value)
    assert text.startswith("422 Invalid scenario")
    for pointer in ("/vehicle/mass_kg", "/simulation/dt_s"):
        line = next(l for l in text.splitlines() if l.strip().startswith(pointer))
        assert len(line) > len(pointer) + 4, line  # the detail follows the pointer


def test_handles_from_an_id_and_a_studys_run_by_index(qs, short):
    run = qs.run(short)
    again = Run.from_id(qs, run.id)
    assert again.job.summary == run.job.summary and again.metrics["steps"] == 1000
    cmp = qs.compare(short, ["hierarchical", "geometric"])
    assert Comparison.from_id(qs, cmp.id).job.raw["table"] == cmp.job.raw["table"]
    study = qs.batch(short, sweep={"controller.kp": [4.0, 9.0, 16.0]}, keep="summary").wait()
    same = Study.from_id(qs, study.id)
    assert same.job.counts == study.job.counts
    labels = [study.run(i).job.raw["label"]["controller.kp"] for i in range(3)]
    assert labels == [4.0, 9.0, 16.0]
    with pytest.raises(IndexError):
        study.run(3)


def test_the_side_by_side_metrics_are_a_numeric_frame_in_the_servers_order(qs, short):
    cmp = qs.compare(short, ["hierarchical", "geometric"])
    df = cmp.metrics
    rows = cmp.job.raw["table"]["rows"]
    assert list(df.index) == [r["metric"] for r in rows]
    assert list(df.columns) == ["hierarchical", "geometric"]
    assert all(str(t) == "float64" for t in df.dtypes)
    assert df.loc["steps", "geometric"] == 1000.0
    assert df.attrs["units"]["position_error_max_m"] == "m"
    assert df.attrs["better"]["min_clearance_m"] == "higher"
    # The samples under the name that says what they are (and the first name still).
    samples = cmp.samples.to_pandas()
    assert set(samples["controller"]) == {"hierarchical", "geometric"}
    assert cmp.table is cmp.samples


def test_runs_comparisons_studies_tables_and_figures_display_in_a_notebook(qs, short):
    run = qs.run(short)
    html = run._repr_html_()
    assert "completed" in html and "position_error_max_m" in html and "<svg" in html
    assert repr(run) == f"<Run {run.id} succeeded>"
    fig = run.plot("position_error.svg")
    assert isinstance(fig, Figure) and fig._repr_svg_().lstrip().startswith("<svg")
    table = run.samples._repr_html_()
    assert "thrust_n" in table and "<small>N</small>" in table and "101 rows" in table
    cmp = qs.compare(short, ["hierarchical", "geometric"])
    html = cmp._repr_html_()
    assert "<th>hierarchical</th><th>geometric</th>" in html and "overflow-x:auto" in html
    study = qs.batch(short, sweep={"controller.kp": [4.0, 16.0]}, keep="summary").wait()
    html = study._repr_html_()
    assert "2/2 ended" in html and "controller.kp" in html and ">jobs<" in html


def test_units_reach_polars_and_any_parquet_reader(qs, short):
    run = qs.run(short)
    units = read_units(run.samples.parquet)
    assert units["thrust_n"] == "N" and units["t_s"] == "s"
    assert units == run.samples.units
    pl = pytest.importorskip("polars")
    df = run.samples.to_polars()
    assert isinstance(df, pl.DataFrame) and df.units["z_m"] == "m"
    study = qs.batch(short, sweep={"controller.kp": [4.0, 16.0]}, keep="summary").wait()
    assert read_units(study.metrics.parquet)["position_error_max_m"] == "m"


def test_progress_writes_a_line_per_tenth_where_it_cannot_rewrite_one(monkeypatch):
    import sys

    import quadsim_client._display as display

    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    monkeypatch.setitem(sys.modules, "tqdm.auto", None)  # as if tqdm were not installed
    progress = Progress()
    assert progress._tqdm is None
    for done in range(0, 101, 5):
        counts = {"succeeded": done, "queued": 100 - done, "failed": 0}
        progress(Job(id="b" * 36, kind="batch", state="succeeded" if done == 100 else "running", counts=counts))
    lines = err.getvalue().splitlines()
    assert len(lines) == 11, lines  # 0 % and each tenth after it
    assert "\r" not in err.getvalue() and lines[-1].endswith("100/100 jobs (100 %), 0 failed")
    assert display.outcome_line({"outcome": "goal_reached", "end_time_s": 50.0, "metrics": {"goal_reached_time_s": 29.44}}) == "goal_reached at t = 29.44 s (run ended at 50 s)"
