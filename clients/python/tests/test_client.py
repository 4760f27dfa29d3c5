"""The client against a real server: every operation, the handles a script uses, errors as
exceptions, the async client, and the retry of 503 (on a mock transport)."""

from __future__ import annotations

import asyncio
import json

import httpx
import pytest

from quadsim_client import AsyncClient, Client, JobFailed, ProblemError, Table
from conftest import ROOT


def test_every_operation_of_the_api_is_a_method_of_both_clients():
    doc = json.loads((ROOT / "openapi" / "openapi.json").read_text())
    ids = [op["operationId"] for ops in doc["paths"].values() for op in ops.values()]
    assert len(ids) > 20
    missing = [i for i in ids if not callable(getattr(Client, i, None))]
    missing += [f"async {i}" for i in ids if not asyncio.iscoroutinefunction(getattr(AsyncClient, i, None))]
    assert not missing, f"operations the client does not cover: {missing}"


def test_service_documents(qs):
    assert qs.healthz()["status"] == "pass"
    assert qs.readyz()["ready"] is True
    assert "quadsim_jobs" in qs.metrics()
    assert qs.openapi()["openapi"].startswith("3.")
    schema = qs.get_scenario_schema()
    assert schema["properties"]["vehicle"]["$ref"] == "#/$defs/VehicleFile"
    assert schema["$defs"]["VehicleFile"]["properties"]["mass_kg"]["minimum"] > 0
    names = [s["name"] for s in qs.list_scenarios()]
    assert "report-4-geometric" in names
    vehicles = {v["name"]: v["vehicle"] for v in qs.list_vehicles()}
    assert vehicles["hummingbird"]["mass_kg"] == 0.5
    assert len(vehicles["firefly"]["rotors"]["layout"]["rotors"]) == 6


def test_a_run_gives_its_samples_with_units_and_its_figures(qs, short):
    run = qs.run(short)
    assert run.job.state == "succeeded" and run.job.outcome == "completed"
    assert run.metrics["steps"] == 1000
    df = run.samples.to_pandas()
    assert len(df) == 101 and df["t_s"].iloc[-1] == pytest.approx(1.0)
    assert df.attrs["units"]["thrust_n"] == "N" and df.attrs["units"]["z_m"] == "m"
    assert df.attrs["metadata"]["quadsim.frame"] == "NED"
    assert df.attrs["metadata"]["quadsim.summary"]["outcome"] == "completed"
    table = run.samples.to_arrow()
    assert table.schema.field("thrust_n").metadata[b"unit"] == b"N"
    doc = qs.get_job_result(run.id)
    assert doc["columns"]["t_s"] == list(df["t_s"])
    assert run.plot("position_error.svg").lstrip().startswith("<svg")
    assert "<html" in run.report().lower()


def test_errors_are_problems_with_pointers(qs, short):
    bad = json.loads(json.dumps(short))
    bad["vehicle"]["mass_kg"] = -1.2
    with pytest.raises(ProblemError) as e:
        qs.submit_job(bad)
    assert e.value.status == 422 and e.value.type.endswith("invalid-scenario")
    assert "/vehicle/mass_kg" in [p["pointer"] for p in e.value.errors]
    v = qs.validate_scenario(bad)
    assert v.valid is False and "/vehicle/mass_kg" in [p["pointer"] for p in v.errors]
    assert qs.validate_scenario(short).valid is True
    with pytest.raises(ProblemError) as e:
        qs.get_job("no-such-job")
    assert e.value.status == 404


def test_a_comparison_stacks_each_controllers_samples(qs, short):
    cmp = qs.compare(short, ["hierarchical", "geometric"])
    assert cmp.job.counts["succeeded"] == 2
    df = cmp.table.to_pandas()
    assert sorted(df["controller"].unique()) == ["geometric", "hierarchical"]
    assert cmp.plot("position_error.svg").lstrip().startswith("<svg")
    assert "<html" in cmp.report().lower()


def test_a_study_waits_and_reads_its_tables(qs, short):
    seen = []
    study = qs.batch(short, sweep={"controller.kp": [4.0, 16.0]}, draws={"count": 3, "seed": 1, "parameters": {"vehicle.mass_kg": {"type": "uniform", "low": 1.0, "high": 1.4}}}, keep="summary")
    study.wait(progress=seen.append)
    assert study.job.state == "succeeded" and seen[-1].finished
    metrics = study.metrics.to_pandas()
    assert len(metrics) == 6 and metrics["vehicle.mass_kg"].between(1.0, 1.4).all()
    summary = study.summary.to_pandas()
    assert list(summary["controller.kp"]) == [4.0, 16.0] and list(summary["jobs"]) == [3, 3]
    assert study.plot("position_error_max_m.svg").lstrip().startswith("<svg")
    assert "<html" in study.report().lower()
    assert qs.get_batch(study.id, limit=2).raw["jobs"].__len__() == 2


def test_a_dry_run_says_what_a_study_would_queue_and_a_refusal_is_an_exception(qs, short):
    from quadsim_client._flows import study_document

    draws = {"count": 20, "seed": 3, "parameters": {"vehicle.mass_kg": {"type": "uniform", "low": -1.0, "high": 2.0}}}
    refused = study_document(short, draws=draws, keep="summary")
    with pytest.raises(ProblemError) as e:
        qs.dry_run_batch(refused)
    assert e.value.status == 422 and "child" in e.value.detail
    skipped = study_document(short, draws=draws, keep="summary", on_invalid="skip")
    dry = qs.dry_run_batch(skipped)
    assert dry["dry_run"] is True and dry["skipped"] > 0 and dry["jobs"] + dry["skipped"] == 20
    assert all(c["vehicle.mass_kg"] > 0 for c in dry["children"])
    assert dry["first_invalid"]["error"]["errors"][0]["pointer"] == "/base/vehicle/mass_kg"


def test_jobs_pages_keep_their_filters(qs, short):
    for _ in range(3):
        qs.run(short)
    everything = [j.id for j in qs.jobs(state="succeeded", kind="run")]
    paged = [j.id for j in qs.jobs(state="succeeded", kind="run", page_size=2)]
    assert len(paged) >= 3 and paged == everything


def test_cancel_then_delete(qs, short):
    long = json.loads(json.dumps(short))
    long["simulation"]["duration_s"] = 600.0
    job = qs.submit_job(long)
    qs.cancel_job(job.id)
    ended = qs.wait(job, timeout_s=60)
    assert ended.state == "cancelled"
    with pytest.raises(JobFailed):
        from quadsim_client._flows import finished

        finished(ended)
    qs.delete_job(job.id)
    with pytest.raises(ProblemError) as e:
        qs.get_job(job.id)
    assert e.value.status == 404


def test_the_async_client_runs_the_same_operations(base_url, short):
    async def main():
        async with AsyncClient(base_url) as aqs:
            run = await aqs.run(short)
            table = await run.samples()
            assert isinstance(table, Table) and len(table) == 101
            assert table is await run.samples(), "fetched once"
            assert (await aqs.get_job_result(run.id))["columns"]
            assert "<svg" in await run.plot("position_error.svg")
            assert (await aqs.healthz())["status"] == "pass"
            ids = [j.id async for j in aqs.jobs(kind="run", page_size=1)]
            assert run.id in ids
            cmp = await aqs.compare(short, ["hierarchical", "geometric"])
            assert set((await cmp.table()).to_arrow().column("controller").to_pylist()) == {"hierarchical", "geometric"}
            study = await aqs.batch(short, sweep={"controller.kp": [4.0, 8.0]}, keep="summary")
            await study.wait()
            assert len(await study.metrics()) == 2 and len(await study.summary()) == 2

    asyncio.run(main())


def test_the_async_methods_have_the_sync_ones_signatures():
    # Typed once per client, written out so that a type checker sees both: they must agree.
    import inspect

    # `close` and the context manager are `aclose` and `async with` on the other side.
    names = [n for n, v in vars(Client).items() if callable(v) and not n.startswith("_") and n not in ("jobs", "close")]
    assert len(names) > 30
    for name in names:
        sync, asyn = getattr(Client, name), getattr(AsyncClient, name)
        assert inspect.iscoroutinefunction(asyn), name
        s, a = inspect.signature(sync), inspect.signature(asyn)
        assert list(s.parameters) == list(a.parameters), name
        for p in s.parameters:
            assert s.parameters[p].annotation == a.parameters[p].annotation, (name, p)
        returns = [str(x.return_annotation).strip("'\"") for x in (s, a)]
        handles = {"Run": "AsyncRun", "Comparison": "AsyncComparison", "Study": "AsyncStudy"}
        assert handles.get(returns[0], returns[0]) == returns[1], (name, returns)


def test_a_503_is_retried_after_its_retry_after_with_the_same_idempotency_key():
    seen = []

    def answer(request):
        seen.append(request.headers.get("idempotency-key"))
        if len(seen) < 3:
            return httpx.Response(503, headers={"Retry-After": "0"}, json={"type": "x", "title": "Unavailable", "status": 503})
        return httpx.Response(202, json={"id": "j", "kind": "run", "state": "queued"})

    with Client("http://quadsim.test", transport=httpx.MockTransport(answer)) as qs:
        assert qs.submit_job({"name": "x"}).state == "queued"
    assert len(seen) == 3 and seen[0] and len(set(seen)) == 1

    def always(request):
        return httpx.Response(503, headers={"Retry-After": "0"}, json={"type": "x", "title": "Unavailable", "status": 503, "detail": "draining"})

    with Client("http://quadsim.test", transport=httpx.MockTransport(always)) as qs:
        with pytest.raises(ProblemError) as e:
            qs.get_job("j")
    assert e.value.status == 503 and e.value.detail == "draining"


def test_a_type_checker_sees_what_each_method_of_both_clients_takes_and_returns(tmp_path):
    # mypy on a script that uses the clients: right uses pass, wrong ones are caught,
    # the async client's included (its methods are written out, not made at run time).
    mypy = pytest.importorskip("mypy.api")
    good = tmp_path / "good.py"
    good.write_text(
        "from quadsim_client import AsyncClient, Client, Job, Table\n"
        "def use(qs: Client) -> float:\n"
        "    job: Job = qs.get_job('x', wait=1)\n"
        "    t: Table = qs.get_job_result_parquet(job.id)\n"
        "    return job.progress + len(t)\n"
        "async def ause(qs: AsyncClient) -> float:\n"
        "    job: Job = await qs.get_job('x', wait=1)\n"
        "    run = await qs.run({})\n"
        "    t: Table = await run.samples()\n"
        "    study = await (await qs.batch({}, sweep={'controller.kp': [1.0]})).wait()\n"
        "    s: Table = await study.summary()\n"
        "    return job.progress + len(t) + len(s)\n"
    )
    bad = tmp_path / "bad.py"
    bad.write_text(
        "from quadsim_client import AsyncClient\n"
        "async def ause(qs: AsyncClient) -> None:\n"
        "    name: str = await qs.get_job('x')\n"
        "    await qs.get_batch(3)\n"
    )
    out, _, status = mypy.run(["--no-incremental", "--ignore-missing-imports", str(good)])
    assert status == 0, out
    out, _, status = mypy.run(["--no-incremental", "--ignore-missing-imports", str(bad)])
    assert status == 1, out
    assert 'has type "Job", variable has type "str"' in out and '"get_batch" of "AsyncClient"' in out, out
