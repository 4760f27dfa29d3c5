"""The sync `Client` and the async `AsyncClient`: each drives the flows of `_flows`
(the operations, written once) over httpx, retrying 503 after its Retry-After, and wraps
what a researcher holds on to (a run, a comparison, a study) in a handle."""

from __future__ import annotations

import asyncio
import time
from typing import Any, AsyncIterator, Callable, Dict, Iterable, Iterator, List, Mapping, Optional

import httpx

from . import _display as d
from . import _flows as f
from ._display import Figure, Progress
from .models import Job, JobPage, Validation
from .tables import Table

#: Connect, write and pool timeouts; reads get `read_timeout_s`, and long polls their wait
#: plus `_flows.READ_MARGIN_S` (httpx's default of 5 s would cut every `?wait=30`).
_TIMEOUTS = dict(connect=10.0, write=60.0, pool=30.0)


def _headers(api_key: Optional[str]) -> Dict[str, str]:
    h = {"User-Agent": "quadsim-client/0.1"}
    if api_key:
        h["Authorization"] = f"Bearer {api_key}"
    return h


def _build(client: Any, request: f.Request) -> httpx.Request:
    extensions = {}
    if request.timeout_s is not None:
        extensions["timeout"] = httpx.Timeout(request.timeout_s, **_TIMEOUTS).as_dict()
    return client.build_request(
        request.method,
        request.path,
        params=request.params,
        json=request.json,
        headers=request.headers,
        extensions=extensions,
    )


def _progress(progress: Any) -> Optional[Callable[[Job], None]]:
    """`progress=True`: a fresh `Progress` display; a callable: itself, called with the
    job's view after each poll."""
    if progress is True:
        return Progress()
    return progress or None


class Client:
    """A quadsim server, synchronously: `Client("http://127.0.0.1:8080")`.

    The methods named like the API's operations (`submit_job`, `get_batch_metrics`, ...)
    are one request each; `run`, `compare` and `batch` submit and hand back a handle.
    """

    def __init__(self, base_url: str, api_key: Optional[str] = None, read_timeout_s: float = 60.0, transport: Optional[httpx.BaseTransport] = None):
        self._http = httpx.Client(
            base_url=base_url.rstrip("/"),
            headers=_headers(api_key),
            timeout=httpx.Timeout(read_timeout_s, **_TIMEOUTS),
            transport=transport,
        )

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def _drive(self, flow: f.Flow) -> Any:
        try:
            request = next(flow)
            while True:
                request = flow.send(self._send(request))
        except StopIteration as stop:
            return stop.value

    def _send(self, request: f.Request) -> httpx.Response:
        attempt = 0
        while True:
            response = self._http.send(_build(self._http, request))
            pause = f.retry_pause(response, attempt) if 503 not in request.ok else None
            if pause is None:
                return f.check(request, response)
            attempt += 1
            time.sleep(pause)

    # --- one request each (the OpenAPI operation ids; each one flow of `_flows`) -----------
    def healthz(self) -> Dict[str, Any]:
        return self._drive(f.healthz())

    def readyz(self) -> Dict[str, Any]:
        return self._drive(f.readyz())

    def metrics(self) -> str:
        return self._drive(f.metrics())

    def openapi(self) -> Dict[str, Any]:
        return self._drive(f.openapi())

    def list_scenarios(self) -> List[Dict[str, Any]]:
        return self._drive(f.list_scenarios())

    def list_vehicles(self) -> List[Dict[str, Any]]:
        """The vehicle presets (`vehicle.preset`), each with every value it sets."""
        return self._drive(f.list_vehicles())

    def get_scenario(self, name: str) -> Dict[str, Any]:
        return self._drive(f.get_scenario(name))

    def get_scenario_schema(self) -> Dict[str, Any]:
        return self._drive(f.get_scenario_schema())

    def validate_scenario(self, scenario: Mapping[str, Any]) -> Validation:
        return self._drive(f.validate_scenario(scenario))

    def submit_job(self, scenario: Mapping[str, Any], idempotency_key: Optional[str] = None) -> Job:
        return self._drive(f.submit_job(scenario, idempotency_key))

    def get_job(self, id: str, wait: Optional[int] = None) -> Job:
        return self._drive(f.get_job(id, wait))

    def list_jobs(self, state: Optional[str] = None, kind: Optional[str] = None, page_size: Optional[int] = None, page_token: Optional[str] = None) -> JobPage:
        return self._drive(f.list_jobs(state, kind, page_size, page_token))

    def cancel_job(self, id: str) -> Job:
        return self._drive(f.cancel_job(id))

    def delete_job(self, id: str) -> None:
        return self._drive(f.delete_job(id))

    def get_job_result(self, id: str) -> Dict[str, Any]:
        return self._drive(f.get_job_result(id))

    def get_job_result_parquet(self, id: str) -> Table:
        return self._drive(f.get_job_result_parquet(id))

    def get_job_plot(self, id: str, file: str) -> Figure:
        return self._drive(f.get_job_plot(id, file))

    def get_job_report(self, id: str) -> str:
        return self._drive(f.get_job_report(id))

    def submit_comparison(self, scenario: Mapping[str, Any], controllers: Optional[Iterable[Any]] = None, idempotency_key: Optional[str] = None) -> Job:
        return self._drive(f.submit_comparison(scenario, controllers, idempotency_key))

    def get_comparison(self, id: str, wait: Optional[int] = None) -> Job:
        return self._drive(f.get_comparison(id, wait))

    def cancel_comparison(self, id: str) -> Job:
        return self._drive(f.cancel_comparison(id))

    def get_comparison_result(self, id: str) -> Dict[str, Any]:
        return self._drive(f.get_comparison_result(id))

    def get_comparison_result_parquet(self, id: str) -> Table:
        return self._drive(f.get_comparison_result_parquet(id))

    def get_comparison_plot(self, id: str, file: str) -> Figure:
        return self._drive(f.get_comparison_plot(id, file))

    def get_comparison_report(self, id: str) -> str:
        return self._drive(f.get_comparison_report(id))

    def submit_batch(self, document: Mapping[str, Any], idempotency_key: Optional[str] = None) -> Job:
        return self._drive(f.submit_batch(document, idempotency_key))

    def dry_run_batch(self, document: Mapping[str, Any]) -> Dict[str, Any]:
        """What `submit_batch(document)` would queue; nothing is."""
        return self._drive(f.dry_run_batch(document))

    def get_batch(self, id: str, wait: Optional[int] = None, after: Optional[int] = None, limit: Optional[int] = None) -> Job:
        return self._drive(f.get_batch(id, wait, after, limit))

    def cancel_batch(self, id: str) -> Job:
        return self._drive(f.cancel_batch(id))

    def get_batch_metrics(self, id: str) -> Dict[str, Any]:
        return self._drive(f.get_batch_metrics(id))

    def get_batch_metrics_parquet(self, id: str) -> Table:
        return self._drive(f.get_batch_metrics_parquet(id))

    def get_batch_summary(self, id: str) -> Dict[str, Any]:
        return self._drive(f.get_batch_summary(id))

    def get_batch_summary_parquet(self, id: str) -> Table:
        return self._drive(f.get_batch_summary_parquet(id))

    def get_batch_plot(self, id: str, file: str, x: Optional[str] = None, by: Optional[str] = None, kind: Optional[str] = None) -> Figure:
        return self._drive(f.get_batch_plot(id, file, x, by, kind))

    def get_batch_report(self, id: str) -> str:
        return self._drive(f.get_batch_report(id))

    # --- what a script writes ---------------------------------------------------------
    def jobs(self, state: Optional[str] = None, kind: Optional[str] = None, page_size: Optional[int] = None) -> Iterator[Job]:
        """Every job (newest first), page after page."""
        token: Optional[str] = None
        while True:
            page = self.list_jobs(state, kind, page_size, token)
            yield from page.jobs
            if not page.next_page_token:
                return
            token = page.next_page_token

    def wait(self, job: Job, timeout_s: Optional[float] = None, progress: Any = None) -> Job:
        return self._drive(f.wait(job, timeout_s, _progress(progress)))

    def run(self, scenario: Mapping[str, Any], timeout_s: Optional[float] = None) -> "Run":
        """Submits `scenario`, waits (long polls), raises `JobFailed` unless it succeeded."""
        return Run(self, self._drive(f.run(scenario, timeout_s)))

    def compare(self, scenario: Mapping[str, Any], controllers: Optional[Iterable[Any]] = None, timeout_s: Optional[float] = None) -> "Comparison":
        """Runs `scenario` under each controller (names or controller sections)."""
        return Comparison(self, self._drive(f.compare(scenario, controllers, timeout_s)))

    def batch(self, base: Optional[Mapping[str, Any]] = None, **study: Any) -> "Study":
        """Submits a study (`sweep=`, `draws=`, `keep=`, `name=`, or `scenarios=`); not
        waited for: `Study.wait()`."""
        return Study(self, self._drive(f.batch(f.study_document(base, **study))))


class _Handle:
    """What a run, a comparison and a study share: the job's view, its figures and its
    report (through the client's `get_{kind}_plot` and `get_{kind}_report`), and a
    handle made from an id (`Run.from_id(qs, id)`)."""

    _kind = "job"

    def __init__(self, client: Client, job: Job):
        self.client, self.job = client, job

    @classmethod
    def from_id(cls, client: Client, id: str):  # type: ignore[no-untyped-def]
        """The handle of job `id` as the server shows it now (not waited for)."""
        return cls(client, getattr(client, f"get_{cls._kind}")(id))

    @property
    def id(self) -> str:
        return self.job.id

    def plot(self, file: str, **params: Any) -> Figure:
        """A figure as SVG text, which a notebook draws (see the API's plot operations for
        `file` and params)."""
        return getattr(self.client, f"get_{self._kind}_plot")(self.id, file, **params)

    def report(self) -> str:
        """The self-contained HTML report."""
        return getattr(self.client, f"get_{self._kind}_report")(self.id)

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.id} {self.job.state}>"


class Run(_Handle):
    """A finished run; its samples are fetched once, when first asked for."""

    _samples: Optional[Table] = None
    _map: Optional[str] = None

    @property
    def metrics(self) -> Dict[str, Any]:
        return self.job.metrics

    @property
    def samples(self) -> Table:
        if self._samples is None:
            self._samples = self.client.get_job_result_parquet(self.id)
        return self._samples

    def _repr_html_(self) -> str:
        """Notebooks: the outcome, the key metrics and the path from above."""
        if self._map is None and self.job.state == "succeeded":
            self._map = self.plot("trajectory_top.svg")
        return d.run_html(self.job, self._map)


def _metrics_frame(job: Job) -> Any:
    """A comparison's side-by-side table as a pandas DataFrame: one row per metric, one
    column per controller (floats, NaN where a run has no value), in the server's order;
    `attrs` holds each row's unit, which way is better, and the best controller."""
    import pandas as pd

    controllers, rows = d.comparison_rows(job)
    values = [[(r.get("values") or {}).get(c) for c in controllers] for r in rows]
    df = pd.DataFrame(values, index=[r["metric"] for r in rows], columns=controllers, dtype="float64")
    df.index.name = "metric"
    df.attrs["units"] = {r["metric"]: r["unit"] for r in rows if r.get("unit")}
    df.attrs["better"] = {r["metric"]: r.get("better") for r in rows}
    df.attrs["best"] = {r["metric"]: r.get("best") for r in rows}
    return df


class Comparison(_Handle):
    """A finished comparison: `metrics`, the side-by-side table; `samples`, every
    controller's samples stacked (fetched once)."""

    _kind = "comparison"
    _samples: Optional[Table] = None

    @property
    def metrics(self) -> Any:
        """The side-by-side metrics as a pandas DataFrame (needs pandas)."""
        return _metrics_frame(self.job)

    @property
    def samples(self) -> Table:
        """Every controller's samples in long form (a leading `controller` column)."""
        if self._samples is None:
            self._samples = self.client.get_comparison_result_parquet(self.id)
        return self._samples

    @property
    def table(self) -> Table:
        """The stacked samples under their first name; `samples` says what they are."""
        return self.samples

    def _repr_html_(self) -> str:
        return d.comparison_html(self.job)


class Study(_Handle):
    """A submitted batch: wait for it, then read its tables and figures (the tables can
    also be read while it runs, its unfinished jobs counted as such, so they are read
    anew each time)."""

    _kind = "batch"

    def run(self, index: int) -> Run:
        """The study's run at `index` (0-based, in the study's order), as the server shows
        it now."""
        page = self.client.get_batch(self.id, after=index - 1, limit=1)
        jobs = page.raw.get("jobs") or []
        if index < 0 or not jobs:
            raise IndexError(f"batch {self.id} has no run {index}")
        return Run.from_id(self.client, jobs[0]["id"])

    def _repr_html_(self) -> str:
        """Notebooks: the progress, and the aggregates once there are any."""
        aggregates = self.client.get_batch_summary(self.id) if self.job.finished else None
        return d.study_html(self.job, aggregates)

    def wait(self, timeout_s: Optional[float] = None, progress: Any = None) -> "Study":
        """Long-polls until every child has ended; `progress=True` shows a line on stderr."""
        self.job = self.client.wait(self.job, timeout_s, progress)
        return self

    def cancel(self) -> "Study":
        self.job = self.client.cancel_batch(self.id)
        return self

    @property
    def metrics(self) -> Table:
        return self.client.get_batch_metrics_parquet(self.id)

    @property
    def summary(self) -> Table:
        return self.client.get_batch_summary_parquet(self.id)


class AsyncClient:
    """The same operations as `Client`, as coroutines (`await qs.get_job(id)`)."""

    def __init__(self, base_url: str, api_key: Optional[str] = None, read_timeout_s: float = 60.0, transport: Optional[httpx.AsyncBaseTransport] = None):
        self._http = httpx.AsyncClient(
            base_url=base_url.rstrip("/"),
            headers=_headers(api_key),
            timeout=httpx.Timeout(read_timeout_s, **_TIMEOUTS),
            transport=transport,
        )

    async def aclose(self) -> None:
        await self._http.aclose()

    async def __aenter__(self) -> "AsyncClient":
        return self

    async def __aexit__(self, *exc: Any) -> None:
        await self.aclose()

    async def _drive(self, flow: f.Flow) -> Any:
        try:
            request = next(flow)
            while True:
                request = flow.send(await self._send(request))
        except StopIteration as stop:
            return stop.value

    async def _send(self, request: f.Request) -> httpx.Response:
        attempt = 0
        while True:
            response = await self._http.send(_build(self._http, request))
            pause = f.retry_pause(response, attempt) if 503 not in request.ok else None
            if pause is None:
                return f.check(request, response)
            attempt += 1
            await asyncio.sleep(pause)

    # --- one request each (the OpenAPI operation ids; each one flow of `_flows`) -----------
    async def healthz(self) -> Dict[str, Any]:
        return await self._drive(f.healthz())

    async def readyz(self) -> Dict[str, Any]:
        return await self._drive(f.readyz())

    async def metrics(self) -> str:
        return await self._drive(f.metrics())

    async def openapi(self) -> Dict[str, Any]:
        return await self._drive(f.openapi())

    async def list_scenarios(self) -> List[Dict[str, Any]]:
        return await self._drive(f.list_scenarios())

    async def list_vehicles(self) -> List[Dict[str, Any]]:
        return await self._drive(f.list_vehicles())

    async def get_scenario(self, name: str) -> Dict[str, Any]:
        return await self._drive(f.get_scenario(name))

    async def get_scenario_schema(self) -> Dict[str, Any]:
        return await self._drive(f.get_scenario_schema())

    async def validate_scenario(self, scenario: Mapping[str, Any]) -> Validation:
        return await self._drive(f.validate_scenario(scenario))

    async def submit_job(self, scenario: Mapping[str, Any], idempotency_key: Optional[str] = None) -> Job:
        return await self._drive(f.submit_job(scenario, idempotency_key))

    async def get_job(self, id: str, wait: Optional[int] = None) -> Job:
        return await self._drive(f.get_job(id, wait))

    async def list_jobs(self, state: Optional[str] = None, kind: Optional[str] = None, page_size: Optional[int] = None, page_token: Optional[str] = None) -> JobPage:
        return await self._drive(f.list_jobs(state, kind, page_size, page_token))

    async def cancel_job(self, id: str) -> Job:
        return await self._drive(f.cancel_job(id))

    async def delete_job(self, id: str) -> None:
        return await self._drive(f.delete_job(id))

    async def get_job_result(self, id: str) -> Dict[str, Any]:
        return await self._drive(f.get_job_result(id))

    async def get_job_result_parquet(self, id: str) -> Table:
        return await self._drive(f.get_job_result_parquet(id))

    async def get_job_plot(self, id: str, file: str) -> Figure:
        return await self._drive(f.get_job_plot(id, file))

    async def get_job_report(self, id: str) -> str:
        return await self._drive(f.get_job_report(id))

    async def submit_comparison(self, scenario: Mapping[str, Any], controllers: Optional[Iterable[Any]] = None, idempotency_key: Optional[str] = None) -> Job:
        return await self._drive(f.submit_comparison(scenario, controllers, idempotency_key))

    async def get_comparison(self, id: str, wait: Optional[int] = None) -> Job:
        return await self._drive(f.get_comparison(id, wait))

    async def cancel_comparison(self, id: str) -> Job:
        return await self._drive(f.cancel_comparison(id))

    async def get_comparison_result(self, id: str) -> Dict[str, Any]:
        return await self._drive(f.get_comparison_result(id))

    async def get_comparison_result_parquet(self, id: str) -> Table:
        return await self._drive(f.get_comparison_result_parquet(id))

    async def get_comparison_plot(self, id: str, file: str) -> Figure:
        return await self._drive(f.get_comparison_plot(id, file))

    async def get_comparison_report(self, id: str) -> str:
        return await self._drive(f.get_comparison_report(id))

    async def submit_batch(self, document: Mapping[str, Any], idempotency_key: Optional[str] = None) -> Job:
        return await self._drive(f.submit_batch(document, idempotency_key))

    async def dry_run_batch(self, document: Mapping[str, Any]) -> Dict[str, Any]:
        """What `submit_batch(document)` would queue; nothing is."""
        return await self._drive(f.dry_run_batch(document))

    async def get_batch(self, id: str, wait: Optional[int] = None, after: Optional[int] = None, limit: Optional[int] = None) -> Job:
        return await self._drive(f.get_batch(id, wait, after, limit))

    async def cancel_batch(self, id: str) -> Job:
        return await self._drive(f.cancel_batch(id))

    async def get_batch_metrics(self, id: str) -> Dict[str, Any]:
        return await self._drive(f.get_batch_metrics(id))

    async def get_batch_metrics_parquet(self, id: str) -> Table:
        return await self._drive(f.get_batch_metrics_parquet(id))

    async def get_batch_summary(self, id: str) -> Dict[str, Any]:
        return await self._drive(f.get_batch_summary(id))

    async def get_batch_summary_parquet(self, id: str) -> Table:
        return await self._drive(f.get_batch_summary_parquet(id))

    async def get_batch_plot(self, id: str, file: str, x: Optional[str] = None, by: Optional[str] = None, kind: Optional[str] = None) -> Figure:
        return await self._drive(f.get_batch_plot(id, file, x, by, kind))

    async def get_batch_report(self, id: str) -> str:
        return await self._drive(f.get_batch_report(id))

    async def jobs(self, state: Optional[str] = None, kind: Optional[str] = None, page_size: Optional[int] = None) -> AsyncIterator[Job]:
        token: Optional[str] = None
        while True:
            page = await self.list_jobs(state, kind, page_size, token)
            for job in page.jobs:
                yield job
            if not page.next_page_token:
                return
            token = page.next_page_token

    async def wait(self, job: Job, timeout_s: Optional[float] = None, progress: Any = None) -> Job:
        return await self._drive(f.wait(job, timeout_s, _progress(progress)))

    async def run(self, scenario: Mapping[str, Any], timeout_s: Optional[float] = None) -> "AsyncRun":
        """Submits, waits, raises unless it succeeded (`await run.samples()`)."""
        return AsyncRun(self, await self._drive(f.run(scenario, timeout_s)))

    async def compare(self, scenario: Mapping[str, Any], controllers: Optional[Iterable[Any]] = None, timeout_s: Optional[float] = None) -> "AsyncComparison":
        """Runs `scenario` under each controller (`await cmp.samples()`)."""
        return AsyncComparison(self, await self._drive(f.compare(scenario, controllers, timeout_s)))

    async def batch(self, base: Optional[Mapping[str, Any]] = None, **study: Any) -> "AsyncStudy":
        """Submits a study; not waited for: `await study.wait()`."""
        return AsyncStudy(self, await self._drive(f.batch(f.study_document(base, **study))))


class _AsyncHandle:
    """`_Handle` for the async client: the same reads, as coroutines."""

    _kind = "job"

    def __init__(self, client: AsyncClient, job: Job):
        self.client, self.job = client, job

    @property
    def id(self) -> str:
        return self.job.id

    @classmethod
    async def from_id(cls, client: AsyncClient, id: str):  # type: ignore[no-untyped-def]
        """The handle of job `id` as the server shows it now (not waited for)."""
        return cls(client, await getattr(client, f"get_{cls._kind}")(id))

    async def plot(self, file: str, **params: Any) -> Figure:
        """A figure as SVG text, which a notebook draws."""
        return await getattr(self.client, f"get_{self._kind}_plot")(self.id, file, **params)

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.id} {self.job.state}>"

    def _repr_html_(self) -> str:
        """Notebooks: what the job's view holds (nothing is fetched: a repr cannot await)."""
        return {"job": d.run_html, "comparison": d.comparison_html}.get(self._kind, d.study_html)(self.job)

    async def report(self) -> str:
        """The self-contained HTML report."""
        return await getattr(self.client, f"get_{self._kind}_report")(self.id)


class AsyncRun(_AsyncHandle):
    """A finished run; `await run.samples()` fetches its samples once."""

    _samples: Optional[Table] = None

    @property
    def metrics(self) -> Dict[str, Any]:
        return self.job.metrics

    async def samples(self) -> Table:
        if self._samples is None:
            self._samples = await self.client.get_job_result_parquet(self.id)
        return self._samples


class AsyncComparison(_AsyncHandle):
    """A finished comparison: `cmp.metrics`, the side-by-side table; `await
    cmp.samples()`, every controller's samples stacked."""

    _kind = "comparison"
    _samples: Optional[Table] = None

    @property
    def metrics(self) -> Any:
        """The side-by-side metrics as a pandas DataFrame (already in the job's view)."""
        return _metrics_frame(self.job)

    async def samples(self) -> Table:
        if self._samples is None:
            self._samples = await self.client.get_comparison_result_parquet(self.id)
        return self._samples

    async def table(self) -> Table:
        """The stacked samples under their first name; `samples` says what they are."""
        return await self.samples()


class AsyncStudy(_AsyncHandle):
    """A submitted batch, for the async client."""

    _kind = "batch"

    async def wait(self, timeout_s: Optional[float] = None, progress: Any = None) -> "AsyncStudy":
        self.job = await self.client.wait(self.job, timeout_s, progress)
        return self

    async def run(self, index: int) -> AsyncRun:
        """The study's run at `index` (0-based), as the server shows it now."""
        page = await self.client.get_batch(self.id, after=index - 1, limit=1)
        jobs = page.raw.get("jobs") or []
        if index < 0 or not jobs:
            raise IndexError(f"batch {self.id} has no run {index}")
        return await AsyncRun.from_id(self.client, jobs[0]["id"])

    async def cancel(self) -> "AsyncStudy":
        self.job = await self.client.cancel_batch(self.id)
        return self

    async def metrics(self) -> Table:
        return await self.client.get_batch_metrics_parquet(self.id)

    async def summary(self) -> Table:
        return await self.client.get_batch_summary_parquet(self.id)
