"""A Python client for quadsim, the quadrotor simulation service.

    from quadsim_client import Client
    qs = Client("http://127.0.0.1:8080", api_key=None)
    run = qs.run(scenario)              # submit, wait (long polls), raise on failure
    df = run.samples.to_pandas()        # units in df.attrs["units"]
    cmp = qs.compare(scenario, ["hierarchical", "geometric"]); cmp.metrics; cmp.samples
    study = qs.batch(base, sweep={"controller.kv": [2.0, 8.0]}, keep="summary")
    study.wait(progress=True); study.metrics.to_pandas(); study.run(0)
    Run.from_id(qs, job_id)             # a handle from an id; likewise Comparison, Study
"""

from ._display import Figure, Progress
from .client import AsyncClient, AsyncComparison, AsyncRun, AsyncStudy, Client, Comparison, Run, Study
from .errors import JobFailed, ProblemError, QuadsimError, WaitTimeout
from .models import Job, JobPage, Validation
from .tables import UNITS_KEY, Table, read_units

__all__ = [
    "AsyncClient",
    "AsyncComparison",
    "AsyncRun",
    "AsyncStudy",
    "Client",
    "Comparison",
    "Figure",
    "Job",
    "JobFailed",
    "JobPage",
    "Progress",
    "ProblemError",
    "QuadsimError",
    "Run",
    "Study",
    "Table",
    "UNITS_KEY",
    "Validation",
    "WaitTimeout",
    "read_units",
]
