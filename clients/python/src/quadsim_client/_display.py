"""What a notebook shows of a run, a comparison, a study and a figure (`_repr_html_`,
`_repr_svg_`), and the progress display of `wait(progress=True)`: a tqdm bar where tqdm
is installed (`tqdm.auto`, the widget in Jupyter), else a line on stderr. Rendered from
the documents the server sent; nothing here asks the server anything."""

from __future__ import annotations

import html
import sys
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple

from .models import Job

#: The terminal states, as `_flows.TERMINAL`.
_TERMINAL = ("succeeded", "failed", "cancelled")

#: The metrics a run's card shows, when the run has them (the rest are in `run.metrics`).
KEY_METRICS = (
    "position_error_max_m",
    "position_error_rms_m",
    "position_error_final_m",
    "velocity_error_max_m_s",
    "attitude_error_max_rad",
    "settling_time_1e3_s",
    "goal_reached_time_s",
    "min_clearance_m",
    "control_effort",
    "steps",
)


class Figure(str):
    """A figure's SVG text (a `str`), which a notebook draws."""

    def _repr_svg_(self) -> str:
        return str(self)


def number(v: Any) -> str:
    """A value as a table cell: integers whole, other numbers to five significant digits."""
    if v is None:
        return "–"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, int) or (isinstance(v, float) and v.is_integer() and abs(v) < 1e15):
        return f"{int(v)}"
    if isinstance(v, float):
        return f"{v:.5g}"
    return str(v)


def table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """An HTML table in a scroll container (wide tables scroll, the page does not)."""
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(number(c))}</td>" for c in r) + "</tr>" for r in rows)
    return f'<div style="overflow-x:auto"><table><tr>{head}</tr>{body}</table></div>'


def outcome_line(summary: Dict[str, Any]) -> str:
    """`goal_reached at t = 29.44 s (run ended at 50 s)`: the time the outcome happened,
    not the end of the run, where they differ."""
    outcome = summary.get("outcome", "?")
    end = summary.get("end_time_s")
    at = (summary.get("metrics") or {}).get("goal_reached_time_s") if outcome == "goal_reached" else None
    if at is not None and end is not None and at != end:
        return f"{outcome} at t = {number(at)} s (run ended at {number(end)} s)"
    return f"{outcome} at t = {number(end)} s"


def job_html(job: Job, body: str = "") -> str:
    """A card: kind, id and state on top, then `body`."""
    return (
        f"<div><b>quadsim {html.escape(job.kind)}</b> <code>{html.escape(job.id)}</code> "
        f"— {html.escape(job.state)}{body}</div>"
    )


def run_html(job: Job, map_svg: Optional[str] = None) -> str:
    """A run: its outcome, its key metrics and (when given) its path from above."""
    summary = job.summary or {}
    if not summary:
        return job_html(job)
    metrics = summary.get("metrics") or {}
    rows = [(k, metrics[k]) for k in KEY_METRICS if k in metrics]
    body = (
        f"<p>{html.escape(outcome_line(summary))}; controller {html.escape(str(summary.get('controller', '?')))}</p>"
        + table(("metric", "value"), rows)
        + (f'<div style="max-width:600px">{map_svg}</div>' if map_svg else "")
    )
    return job_html(job, body)


def comparison_rows(job: Job) -> Tuple[List[str], List[Dict[str, Any]]]:
    """(controllers, rows) of a comparison's side-by-side table, in the server's order."""
    t = job.raw.get("table") or {}
    return list(t.get("controllers") or []), list(t.get("rows") or [])


def comparison_html(job: Job) -> str:
    """A comparison: one row per metric, one column per controller, the best in bold."""
    controllers, rows = comparison_rows(job)
    if not rows:
        return job_html(job)
    head = "".join(f"<th>{html.escape(c)}</th>" for c in ["metric", *controllers])
    body = []
    for r in rows:
        cells = [f"<td>{html.escape(r['metric'])}</td>"]
        for c in controllers:
            text = html.escape(number((r.get("values") or {}).get(c)))
            cells.append(f"<td><b>{text}</b></td>" if r.get("best") == c else f"<td>{text}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return job_html(job, f'<div style="overflow-x:auto"><table><tr>{head}</tr>{"".join(body)}</table></div>')


def counts_line(job: Job) -> str:
    """`412/1000 ended (3 failed)` of a parent's counts."""
    counts = job.counts or {}
    total = sum(v for k, v in counts.items() if k != "skipped")
    done = sum(counts.get(s, 0) for s in _TERMINAL)
    failed = counts.get("failed", 0)
    return f"{done}/{total} ended" + (f" ({failed} failed)" if failed else "")


def study_html(job: Job, aggregates: Optional[Dict[str, Any]] = None) -> str:
    """A study: its progress and, when given, its aggregates (the summary's columnar JSON:
    the cells' values, jobs, successes and the median of each metric the page has room
    for)."""
    body = f"<p>{html.escape(counts_line(job))}</p>"
    if aggregates:
        order = list(aggregates.get("column_order") or [])
        cols = aggregates.get("columns") or {}
        shown = [c for c in order[: order.index("jobs")]] if "jobs" in order else []
        shown += [c for c in ("jobs", "successes", "success_rate") if c in cols]
        shown += [c for c in order if c.endswith("_p50")][:4]
        n = int(aggregates.get("rows") or 0)
        body += table(shown, ([cols[c][i] for c in shown] for i in range(n)))
    return job_html(job, body)


class Progress:
    """`wait(progress=True)`: a tqdm bar (`tqdm.auto`: a widget in Jupyter, text in a
    terminal) where tqdm is installed; else a line on stderr, rewritten in place on a
    terminal and one line per tenth elsewhere (a notebook or a CI log shows each)."""

    def __init__(self) -> None:
        self._bar: Any = None
        self._tenth = -1
        try:
            from tqdm.auto import tqdm

            self._tqdm: Any = tqdm
        except ImportError:
            self._tqdm = None

    def __call__(self, job: Job) -> None:
        counts = job.counts or {}
        total = sum(v for k, v in counts.items() if k != "skipped") or 1
        done = sum(counts.get(s, 0) for s in _TERMINAL)
        failed = counts.get("failed", 0)
        if self._tqdm is not None:
            if self._bar is None:
                self._bar = self._tqdm(total=total, desc=f"{job.kind} {job.id[:13]}", unit="job")
            self._bar.n = done
            self._bar.set_postfix_str(f"{job.state}, {failed} failed", refresh=False)
            self._bar.refresh()
            if job.finished:
                self._bar.close()
            return
        line = f"{job.kind} {job.id[:13]} {job.state}: {done}/{total} jobs ({100 * done / total:.0f} %), {failed} failed"
        if sys.stderr.isatty():
            sys.stderr.write(f"\r{line}" + ("\n" if job.finished else ""))
        else:
            tenth = 10 * done // total
            if tenth == self._tenth and not job.finished:
                return
            self._tenth = tenth
            sys.stderr.write(f"{line}\n")
        sys.stderr.flush()
