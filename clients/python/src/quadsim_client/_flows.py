"""Every operation of the quadsim API, written once, without I/O.

Each operation is a generator ("flow") that yields the `Request`s it needs and receives
each one's `httpx.Response`; its return value is the operation's result. The sync
`Client` and the async `AsyncClient` only drive these flows (send, retry, sleep), so a
path, a parameter, a long-poll loop or an error rule is written here and nowhere else.
The method names of both clients are the OpenAPI document's operation ids (a test checks
that every operation is covered).
"""

from __future__ import annotations

import random
import time
import uuid
from dataclasses import dataclass, field
from typing import Any, Dict, Generator, Iterable, List, Mapping, Optional, Sequence

import httpx

from ._display import Figure
from .errors import JobFailed, ProblemError, WaitTimeout
from .models import Job, JobPage, Validation
from .tables import Table

#: The longest long poll the server grants (`?wait=N` is capped at 30 s).
MAX_WAIT_S = 30
#: Added to a long poll's wait for the HTTP read timeout: the server answers at the end
#: of the wait, so a read timeout of the wait alone would cut every poll that times out.
READ_MARGIN_S = 30.0
#: 503 (draining, store unavailable) is retried this many times, then raised.
RETRIES = 5
#: Longest pause between retries, whatever Retry-After says.
MAX_RETRY_PAUSE_S = 30.0

TERMINAL = ("succeeded", "failed", "cancelled")


@dataclass(frozen=True)
class Request:
    """One HTTP request of a flow. `timeout_s` overrides the client's read timeout."""

    method: str
    path: str
    params: Optional[Dict[str, Any]] = None
    json: Any = None
    headers: Dict[str, str] = field(default_factory=dict)
    timeout_s: Optional[float] = None
    #: Statuses that are answers, not errors (a 503 of `/readyz`, a 304).
    ok: Sequence[int] = ()


Flow = Generator[Request, httpx.Response, Any]


def check(request: Request, response: httpx.Response) -> httpx.Response:
    """Raises the problem of an error answer (problem+json, or its status alone)."""
    if response.status_code < 400 or response.status_code in request.ok:
        return response
    raise ProblemError.from_response(response)


def retry_pause(response: httpx.Response, attempt: int) -> Optional[float]:
    """Seconds to wait before retrying `response`, or None when it is not retried: a 503
    is, after its Retry-After (or 0.5 s doubling), with ±25 % jitter so that many
    clients do not come back at once."""
    if response.status_code != 503 or attempt >= RETRIES:
        return None
    after = response.headers.get("retry-after", "")
    try:
        base = float(after)
    except ValueError:
        base = 0.5 * 2**attempt
    return min(MAX_RETRY_PAUSE_S, base) * random.uniform(0.75, 1.25)


def _poll_timeout(wait_s: int) -> float:
    return wait_s + READ_MARGIN_S


def _submit_headers(idempotency_key: Optional[str]) -> Dict[str, str]:
    # Every submission carries a key, so that retrying it after a 503 or a lost answer
    # gives the same job, never a second one.
    return {"Idempotency-Key": idempotency_key or str(uuid.uuid4())}


def _job(response: httpx.Response) -> Job:
    return Job.from_json(response.json())


def _view(path: str, wait: Optional[int], **params: Any) -> Flow:
    """A job's view; with `wait`, a long poll (the read timeout then covers the wait)."""
    query = {k: v for k, v in dict(params, wait=wait).items() if v is not None}
    timeout = None if wait is None else _poll_timeout(int(wait))
    return _job((yield Request("GET", path, params=query or None, timeout_s=timeout)))


# --- service ----------------------------------------------------------------------------


def healthz() -> Flow:
    return (yield Request("GET", "/healthz")).json()


def readyz() -> Flow:
    """The readiness document; `ready` is False while the server drains or its store
    fails (503, which is an answer here, not an error)."""
    r = yield Request("GET", "/readyz", ok=(503,))
    doc = r.json()
    doc.setdefault("ready", r.status_code == 200)
    return doc


def metrics() -> Flow:
    return (yield Request("GET", "/metrics")).text


def openapi() -> Flow:
    return (yield Request("GET", "/openapi.json")).json()


# --- scenarios --------------------------------------------------------------------------


def list_scenarios() -> Flow:
    return (yield Request("GET", "/v1/scenarios")).json()["scenarios"]


def list_vehicles() -> Flow:
    return (yield Request("GET", "/v1/vehicles")).json()["vehicles"]


def get_scenario(name: str) -> Flow:
    return (yield Request("GET", f"/v1/scenarios/{name}")).json()


def get_scenario_schema() -> Flow:
    """The JSON Schema of a scenario file (what editors check a file against)."""
    return (yield Request("GET", "/v1/schemas/scenario.json")).json()


def validate_scenario(scenario: Mapping[str, Any]) -> Flow:
    r = yield Request("POST", "/v1/scenarios/validate", json=scenario, ok=(422,))
    return Validation.from_json(r.json())


# --- jobs -------------------------------------------------------------------------------


def submit_job(scenario: Mapping[str, Any], idempotency_key: Optional[str] = None) -> Flow:
    r = yield Request("POST", "/v1/jobs", json=scenario, headers=_submit_headers(idempotency_key))
    return _job(r)


def get_job(id: str, wait: Optional[int] = None) -> Flow:
    return (yield from _view(f"/v1/jobs/{id}", wait))


def list_jobs(
    state: Optional[str] = None,
    kind: Optional[str] = None,
    page_size: Optional[int] = None,
    page_token: Optional[str] = None,
) -> Flow:
    """One page of jobs, newest first (see `JobPage.next_page_token`)."""
    params = {k: v for k, v in [("state", state), ("kind", kind), ("page_size", page_size), ("page_token", page_token)] if v is not None}
    return JobPage.from_json((yield Request("GET", "/v1/jobs", params=params)).json())


def cancel_job(id: str) -> Flow:
    return _job((yield Request("POST", f"/v1/jobs/{id}/cancel")))


def delete_job(id: str) -> Flow:
    yield Request("DELETE", f"/v1/jobs/{id}")
    return None


def _json(path: str) -> Flow:
    """A columnar JSON document (one array per column, with the columns' units)."""
    return (yield Request("GET", path)).json()


def _parquet(path: str) -> Flow:
    """A Parquet answer as a `Table` (units and provenance in its metadata)."""
    return Table((yield Request("GET", path)).content)


def get_job_result(id: str) -> Flow:
    """The samples and summary as columnar JSON."""
    return (yield from _json(f"/v1/jobs/{id}/result"))


def get_job_result_parquet(id: str) -> Flow:
    """The samples as a `Table` (Parquet, with units)."""
    return (yield from _parquet(f"/v1/jobs/{id}/result.parquet"))


def get_job_plot(id: str, file: str) -> Flow:
    """A figure as SVG text (`file` is e.g. `position_error.svg`)."""
    return Figure((yield Request("GET", f"/v1/jobs/{id}/plots/{file}")).text)


def get_job_report(id: str) -> Flow:
    """The job's self-contained HTML report."""
    return (yield Request("GET", f"/v1/jobs/{id}/report")).text


# --- comparisons ------------------------------------------------------------------------


def _controllers(controllers: Iterable[Any]) -> List[Any]:
    # A name alone is the controller with its default gains.
    return [{"type": c} if isinstance(c, str) else c for c in controllers]


def submit_comparison(
    scenario: Mapping[str, Any],
    controllers: Optional[Iterable[Any]] = None,
    idempotency_key: Optional[str] = None,
) -> Flow:
    body: Dict[str, Any] = {"scenario": scenario}
    if controllers is not None:
        body["controllers"] = _controllers(controllers)
    r = yield Request("POST", "/v1/comparisons", json=body, headers=_submit_headers(idempotency_key))
    return _job(r)


def get_comparison(id: str, wait: Optional[int] = None) -> Flow:
    return (yield from _view(f"/v1/comparisons/{id}", wait))


def cancel_comparison(id: str) -> Flow:
    return _job((yield Request("POST", f"/v1/comparisons/{id}/cancel")))


def get_comparison_result(id: str) -> Flow:
    """Every controller's samples stacked, with a `controller` column, as columnar JSON."""
    return (yield from _json(f"/v1/comparisons/{id}/result"))


def get_comparison_result_parquet(id: str) -> Flow:
    """Every controller's samples stacked, with a `controller` column, as a `Table`."""
    return (yield from _parquet(f"/v1/comparisons/{id}/result.parquet"))


def get_comparison_plot(id: str, file: str) -> Flow:
    return Figure((yield Request("GET", f"/v1/comparisons/{id}/plots/{file}")).text)


def get_comparison_report(id: str) -> Flow:
    return (yield Request("GET", f"/v1/comparisons/{id}/report")).text


# --- batches ----------------------------------------------------------------------------


def study_document(
    base: Optional[Mapping[str, Any]] = None,
    *,
    scenarios: Optional[Sequence[Mapping[str, Any]]] = None,
    sweep: Optional[Mapping[str, Sequence[Any]]] = None,
    draws: Optional[Mapping[str, Any]] = None,
    keep: Optional[str] = None,
    name: Optional[str] = None,
    on_invalid: Optional[str] = None,
) -> Dict[str, Any]:
    """The batch document: a list of `scenarios`, or a `base` with a grid `sweep`
    (`{path: [values]}`) and/or Monte Carlo `draws`; `on_invalid` ("refuse", "fail" or
    "skip") says what becomes of an invalid draw."""
    if (base is None) == (scenarios is None):
        raise ValueError("give either base (with sweep and/or draws) or scenarios")
    doc: Dict[str, Any] = {}
    if scenarios is not None:
        doc["scenarios"] = list(scenarios)
    else:
        doc["base"] = base
        if sweep is not None:
            doc["sweep"] = {k: list(v) for k, v in sweep.items()}
        if draws is not None:
            doc["draws"] = dict(draws)
        if on_invalid is not None:
            doc["on_invalid"] = on_invalid
    if keep is not None:
        doc["keep"] = keep
    if name is not None:
        doc["name"] = name
    return doc


def submit_batch(document: Mapping[str, Any], idempotency_key: Optional[str] = None) -> Flow:
    r = yield Request("POST", "/v1/batches", json=document, headers=_submit_headers(idempotency_key))
    return _job(r)


def dry_run_batch(document: Mapping[str, Any]) -> Flow:
    """What submitting `document` would queue, queueing nothing: `jobs`, `cells`, `failed`
    and `skipped` draws, `first_invalid` and the first `children`'s values; raises the
    error the submission would."""
    return (yield Request("POST", "/v1/batches", json=document, params={"dry_run": "true"})).json()


def get_batch(id: str, wait: Optional[int] = None, after: Optional[int] = None, limit: Optional[int] = None) -> Flow:
    """The batch's counts, and a page of its jobs (`after` a position, `limit` of them)."""
    return (yield from _view(f"/v1/batches/{id}", wait, after=after, limit=limit))


def cancel_batch(id: str) -> Flow:
    return _job((yield Request("POST", f"/v1/batches/{id}/cancel")))


def get_batch_metrics(id: str) -> Flow:
    """One row per child (its drawn and swept values, state, outcome and metrics), as
    columnar JSON."""
    return (yield from _json(f"/v1/batches/{id}/metrics"))


def get_batch_metrics_parquet(id: str) -> Flow:
    """One row per child, as a `Table`."""
    return (yield from _parquet(f"/v1/batches/{id}/metrics.parquet"))


def get_batch_summary(id: str) -> Flow:
    """One row per grid cell (counts, success rate with its 95 % Wilson interval, and
    each metric's count, mean, std, min, p5, p50, p95 and max), as columnar JSON."""
    return (yield from _json(f"/v1/batches/{id}/summary"))


def get_batch_summary_parquet(id: str) -> Flow:
    """One row per grid cell, as a `Table`."""
    return (yield from _parquet(f"/v1/batches/{id}/summary.parquet"))


def get_batch_plot(id: str, file: str, x: Optional[str] = None, by: Optional[str] = None, kind: Optional[str] = None) -> Flow:
    params = {k: v for k, v in [("x", x), ("by", by), ("kind", kind)] if v is not None}
    return Figure((yield Request("GET", f"/v1/batches/{id}/plots/{file}", params=params or None)).text)


def get_batch_report(id: str) -> Flow:
    return (yield Request("GET", f"/v1/batches/{id}/report")).text


# --- waiting ----------------------------------------------------------------------------

_GET = {"run": get_job, "comparison": get_comparison, "batch": get_batch}


def wait(job: Job, timeout_s: Optional[float] = None, progress: Any = None) -> Flow:
    """Long-polls `job` until it is finished (no busy loop: each poll waits on the
    server for up to 30 s); `progress(job)` is called with each view. Raises
    `WaitTimeout` after `timeout_s`."""
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    get = _GET[job.kind]
    while job.state not in TERMINAL:
        left = MAX_WAIT_S if deadline is None else deadline - time.monotonic()
        if left <= 0:
            raise WaitTimeout(job)
        job = yield from get(job.id, wait=max(1, min(MAX_WAIT_S, int(left))))
        if progress is not None:
            progress(job)
    return job


def finished(job: Job) -> Job:
    """`job` if it succeeded; else raises `JobFailed` with its problem."""
    if job.state != "succeeded":
        raise JobFailed(job)
    return job


def run(scenario: Mapping[str, Any], timeout_s: Optional[float] = None) -> Flow:
    """Submit a scenario, wait for it, raise unless it succeeded."""
    job = yield from submit_job(scenario)
    return finished((yield from wait(job, timeout_s)))


def compare(scenario: Mapping[str, Any], controllers: Optional[Iterable[Any]] = None, timeout_s: Optional[float] = None) -> Flow:
    job = yield from submit_comparison(scenario, controllers)
    return finished((yield from wait(job, timeout_s)))


def batch(document: Mapping[str, Any]) -> Flow:
    """Submit a batch (not waited for: `Study.wait`)."""
    return (yield from submit_batch(document))
