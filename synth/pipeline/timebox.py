"""Time-boxed runs: ``synth run ... --until 07:30`` or ``--budget 6h``.

A time box is a deadline. Before the scheduler starts a node it asks whether the node's expected
duration fits in what is left (:func:`expected_duration`: a declared estimate, else the duration
a finished run of the same stage and config took); a node that does not fit is not started, nor
is anything that needs it. A node whose duration nothing tells is started. At the deadline, a
running resumable stage (teacher, finetune, route) is stopped as Ctrl-C stops it
(:func:`stopped_at_deadline`): its work folder keeps its last checkpoint (written every
``checkpoint_every`` updates, every ``validate_every`` teacher steps) and the next ``synth run``
resumes it exactly; at most one checkpoint interval of work is redone. A running stage that
cannot resume is left to finish.

The deadline reaches the workers through :data:`DEADLINE_ENV` (seconds since the epoch), set by
``synth run`` before it starts any, so a ``-j N`` worker sees it as the CLI does. Stopping at the
deadline needs no line in any stage's code (which would re-key its runs).
"""

from __future__ import annotations

import contextlib
import fnmatch
import os
import re
import signal
import time
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import TYPE_CHECKING

from synth.errors import ConfigError
from synth.pipeline.store import run_seconds

if TYPE_CHECKING:
    from synth.pipeline.runner import Pipeline

#: Environment variable holding the deadline (seconds since the epoch) stage code stops at.
DEADLINE_ENV = "SYNTH_DEADLINE"
#: ``synth run``'s exit status when the time box left work undone (sysexits' EX_TEMPFAIL: run it again later).
EXIT_TIME_BOX = 75

_DURATION = re.compile(r"^(?:(\d+(?:\.\d+)?)d)?(?:(\d+(?:\.\d+)?)h)?(?:(\d+(?:\.\d+)?)m)?(?:(\d+(?:\.\d+)?)s)?$")


class TimeBoxStop(BaseException):
    """A resumable stage stopped because its time box ended; the next run resumes it from its checkpoint.

    A BaseException, as KeyboardInterrupt is: a stage's ``except Exception`` must not swallow it."""


def parse_duration(text: str | int | float, what: str = "--budget") -> float:
    """Seconds in a duration: ``90`` (minutes), ``45m``, ``6h``, ``1h30m``, ``2d``, ``30s``.

    >>> parse_duration("1h30m"), parse_duration("90"), parse_duration("30s")
    (5400.0, 5400.0, 30.0)
    """
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        return float(text) * 60.0
    s = str(text).strip().lower().replace(" ", "")
    if re.fullmatch(r"\d+(\.\d+)?", s):
        return float(s) * 60.0
    m = _DURATION.match(s)
    if not s or m is None or not any(m.groups()):
        raise ConfigError(f"{what}: expected a duration such as 90 (minutes), 45m, 6h, 1h30m or 30s, got {text!r}")
    d, h, mi, sec = (float(g) if g else 0.0 for g in m.groups())
    return ((d * 24 + h) * 60 + mi) * 60 + sec


def parse_until(text: str, now: datetime | None = None) -> float:
    """The deadline ``--until`` names, in seconds since the epoch: ``HH:MM`` (today, or tomorrow
    once that time has passed) or an ISO date and time ``2025-06-01T07:30``.

    >>> base = datetime(2025, 6, 1, 22, 0)
    >>> datetime.fromtimestamp(parse_until("07:30", base)).isoformat()
    '2025-06-02T07:30:00'
    """
    now = now or datetime.now()
    s = str(text).strip()
    if re.fullmatch(r"\d{1,2}:\d{2}(:\d{2})?", s):
        parts = [int(p) for p in s.split(":")]
        if parts[0] > 23 or parts[1] > 59 or (len(parts) == 3 and parts[2] > 59):
            raise ConfigError(f"--until: {text!r} is not a time of day (HH:MM, 00:00 to 23:59)")
        when = now.replace(hour=parts[0], minute=parts[1], second=parts[2] if len(parts) == 3 else 0, microsecond=0)
        if when <= now:
            when += timedelta(days=1)
        return when.timestamp()
    try:
        when = datetime.fromisoformat(s)
    except ValueError:
        raise ConfigError(f"--until: expected HH:MM or an ISO date and time (2025-06-01T07:30), got {text!r}") from None
    if when.timestamp() <= now.timestamp():
        raise ConfigError(f"--until: {text} has already passed (it is {now.isoformat(timespec='minutes')})")
    return when.timestamp()


def deadline_of(until: str | None, budget: str | None, started: float | None = None) -> float | None:
    """The deadline of ``--until`` and ``--budget`` (the earlier when both are given), or None."""
    started = time.time() if started is None else started
    found = []
    if until:
        found.append(parse_until(until))
    if budget:
        seconds = parse_duration(budget)
        if seconds <= 0:
            raise ConfigError(f"--budget: expected a positive duration, got {budget!r}")
        found.append(started + seconds)
    return min(found) if found else None


def deadline() -> float | None:
    """This process's deadline (:data:`DEADLINE_ENV`), or None when it runs without a time box."""
    value = os.environ.get(DEADLINE_ENV)
    try:
        return float(value) if value else None
    except ValueError:
        return None


def past_deadline() -> bool:
    """True once the time box this process runs in has ended."""
    end = deadline()
    return end is not None and time.time() >= end


@contextlib.contextmanager
def stopped_at_deadline(resumable: bool):
    """Run a node's stage under the time box: a resumable stage still running at the deadline is stopped
    there (SIGALRM raises :class:`TimeBoxStop` in it, which unwinds it as Ctrl-C does: its work folder keeps
    its last checkpoint and the next run resumes it exactly); a stage that cannot resume runs to its end."""
    end = deadline()
    if end is None or not resumable:
        yield
        return

    def alarm(signum, frame):
        _guard["pending"] = True
        if _guard["inside"]:  # not while the store commits a finished run: that one finishes
            raise _stop()

    previous = signal.signal(signal.SIGALRM, alarm)
    _guard.update(pending=False, inside=False)
    signal.setitimer(signal.ITIMER_REAL, max(end - time.time(), 0.001))
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        _guard.update(pending=False, inside=False)


_guard = {"pending": False, "inside": False}


def _stop() -> TimeBoxStop:
    end = deadline() or time.time()
    return TimeBoxStop(f"the time box ended at {time.strftime('%H:%M:%S', time.localtime(end))}; "
                       "resumes from its last checkpoint on the next run")


@contextlib.contextmanager
def stage_body():
    """Around a stage's own function (the runner's call): the only place the deadline's stop is raised."""
    if _guard["pending"]:
        raise _stop()
    _guard["inside"] = True
    try:
        yield
    finally:
        _guard["inside"] = False


def fmt_seconds(seconds: float) -> str:
    """A duration for people: ``45s``, ``12m``, ``3h05m``.

    >>> fmt_seconds(42), fmt_seconds(720), fmt_seconds(11100)
    ('42s', '12m', '3h05m')
    """
    seconds = max(0.0, float(seconds))
    if seconds < 60:
        return f"{seconds:.0f}s"
    if seconds < 3600:
        return f"{seconds / 60:.0f}m"
    return f"{int(seconds // 3600)}h{int(seconds % 3600 // 60):02d}m"


@dataclass(frozen=True)
class Estimate:
    """How long a node is expected to take, and what says so."""

    seconds: float
    source: str


def expected_duration(pipe: Pipeline, node: str) -> Estimate | None:
    """A node's expected duration: the pipeline's ``estimates`` entry (node name or glob), else the
    total duration of the latest finished run (runs root or receipts) of the same stage with the same
    config, else of the same config but its seed; less what an interrupted run of its key has already
    spent (its checkpoint folder counts it). None when nothing tells."""
    n = pipe.nodes[node]
    found = None
    for pattern, text in (pipe.estimates or {}).items():
        if pattern == node or fnmatch.fnmatch(node, pattern):
            found = Estimate(parse_duration(text, f"estimates.{pattern}"), f"declared estimate `{pattern}`")
            break
    if found is None:
        config = n.config_dict
        unseeded = {k: v for k, v in config.items() if k != "seed"}
        same, seed_only = None, None
        for run in pipe.store.runs(n.spec.name, receipts=True):
            other = run.manifest.get("config", {})
            if other == config:
                same = run
            elif {k: v for k, v in other.items() if k != "seed"} == unseeded:
                seed_only = run
        run = same or seed_only
        if run is None:
            return None
        seconds = run_seconds(run.manifest)
        found = Estimate(seconds, f"run {run.key[:12]} ({'same config' if same else 'same config but its seed'})")
    spent = pipe.store.spent_seconds(n.spec.name, pipe.key(node))
    if spent:
        found = Estimate(max(0.0, found.seconds - spent), f"{found.source}, less {fmt_seconds(spent)} already spent")
    return found


def fits(pipe: Pipeline, node: str, end: float, now: float | None = None) -> tuple[bool, str]:
    """Whether ``node`` may start in a time box ending at ``end``: ``(ok, why not)``.

    Past the deadline nothing starts; before it, a node starts unless its expected duration
    (:func:`expected_duration`) goes past the deadline. A node whose duration nothing tells starts.
    """
    now = time.time() if now is None else now
    left = end - now
    if left <= 0:
        return False, "the time box had ended"
    estimate = expected_duration(pipe, node)
    if estimate is not None and estimate.seconds > left:
        return False, f"expected {fmt_seconds(estimate.seconds)} ({estimate.source}), {fmt_seconds(left)} left"
    return True, ""
