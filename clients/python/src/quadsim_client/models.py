"""Typed views of the server's JSON documents. Each keeps the whole document in `raw`, so
fields a newer server adds are never lost."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional


@dataclass
class Job:
    """A job: a run, a comparison or a batch, as `GET /v1/{jobs,comparisons,batches}/{id}`
    shows it."""

    id: str
    kind: str
    state: str
    progress: float = 0.0
    outcome: Optional[str] = None
    #: The run's summary (outcome, metrics, events); a run's only.
    summary: Optional[Dict[str, Any]] = None
    #: The problem of a failed job.
    error: Optional[Dict[str, Any]] = None
    #: A group's children by state (comparisons and batches).
    counts: Optional[Dict[str, int]] = None
    links: Dict[str, str] = field(default_factory=dict)
    raw: Dict[str, Any] = field(default_factory=dict, repr=False)

    @classmethod
    def from_json(cls, doc: Dict[str, Any]) -> "Job":
        return cls(
            id=doc["id"],
            kind=doc["kind"],
            state=doc["state"],
            progress=float(doc.get("progress", 0.0) or 0.0),
            outcome=doc.get("outcome"),
            summary=doc.get("summary"),
            error=doc.get("error"),
            counts=doc.get("counts"),
            links=dict(doc.get("links", {})),
            raw=doc,
        )

    @property
    def metrics(self) -> Dict[str, Any]:
        """The run's summary metrics (empty before it ends)."""
        return dict((self.summary or {}).get("metrics", {}))

    @property
    def finished(self) -> bool:
        return self.state in ("succeeded", "failed", "cancelled")


@dataclass
class JobPage:
    jobs: List[Job]
    #: Empty on the last page.
    next_page_token: str

    @classmethod
    def from_json(cls, doc: Dict[str, Any]) -> "JobPage":
        return cls([Job.from_json(j) for j in doc["jobs"]], doc.get("next_page_token", ""))


@dataclass
class Validation:
    """`POST /v1/scenarios/validate`: whether the scenario is valid, and every problem."""

    valid: bool
    errors: List[Dict[str, Any]]
    name: Optional[str] = None
    steps: Optional[int] = None
    output_rows: Optional[int] = None
    raw: Dict[str, Any] = field(default_factory=dict, repr=False)

    @classmethod
    def from_json(cls, doc: Dict[str, Any]) -> "Validation":
        return cls(
            valid=bool(doc.get("valid", False)),
            errors=list(doc.get("errors", [])),
            name=doc.get("name"),
            steps=doc.get("steps"),
            output_rows=doc.get("output_rows"),
            raw=doc,
        )
