"""The client's exceptions: every error answer of the server is a `ProblemError` carrying
its problem document (RFC 9457: type, title, status, detail, and `errors`, each with the
JSON pointer of the field at fault)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Dict, List, Optional

if TYPE_CHECKING:
    import httpx

    from .models import Job


class QuadsimError(Exception):
    """Base of every exception this client raises."""


class ProblemError(QuadsimError):
    """An error answer (4xx, 5xx) with its problem document."""

    def __init__(self, status: int, problem: Dict[str, Any]):
        self.status = status
        self.problem = problem
        self.type: str = problem.get("type", "about:blank")
        self.title: str = problem.get("title", "")
        self.detail: Optional[str] = problem.get("detail")
        #: Each problem found, `{"pointer": "/vehicle/mass_kg", "detail": ...}`.
        self.errors: List[Dict[str, Any]] = list(problem.get("errors", []))
        super().__init__(f"{status} {self.title}: {self.detail or ''}".rstrip(": "))

    def __str__(self) -> str:
        """The status, title and detail, then each problem on a line of its own at its
        pointer, so that a traceback shows what to fix."""
        lines = [super().__str__()]
        for e in self.errors:
            lines.append(f"  {e.get('pointer') or '/'}: {e.get('detail', '')}")
        return "\n".join(lines)

    @classmethod
    def from_response(cls, response: "httpx.Response") -> "ProblemError":
        try:
            problem = response.json()
            if not isinstance(problem, dict):
                raise ValueError
        except ValueError:
            problem = {"title": response.reason_phrase, "detail": response.text[:200]}
        problem.setdefault("status", response.status_code)
        return cls(response.status_code, problem)


class JobFailed(QuadsimError):
    """A job ended other than succeeded (failed, cancelled); `job.error` is its problem."""

    def __init__(self, job: "Job"):
        self.job = job
        detail = (job.error or {}).get("detail", "")
        super().__init__(f"{job.kind} {job.id} {job.state}" + (f": {detail}" if detail else ""))


class WaitTimeout(QuadsimError):
    """The job was not finished within the wait's timeout (it goes on running)."""

    def __init__(self, job: "Job"):
        self.job = job
        super().__init__(f"{job.kind} {job.id} still {job.state} at the timeout")
