"""Live targets from your own code: ``with arm.follow(lag=0.1) as f: f.push(q)``.

The arm runs ``lag`` seconds behind the newest target on a Catmull-Rom curve through the
targets, sampled at the control rate; every segment is checked against the limits as it is
built (see :mod:`trajgen.stream.follow` for the curve, the retiming and starvation).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from types import TracebackType

import numpy as np

from trajgen.stream.follow import FollowSource, FollowStats
from trajgen.stream.session import StreamReport

__all__ = ["FollowStats", "Follower"]


class Follower:
    """A live-target motion of an :class:`~trajgen.arm.Arm`; made by :meth:`Arm.follow`.

    Use it as a context manager: leaving it closes the follower (the arm comes to rest on the
    last target and holds) and waits for that.

    Attributes
    ----------
    report : StreamReport or None
        After the close: the motion's report; ``report.follow`` holds the counts.
    """

    def __init__(self, arm, lag: float, interval: float | None = None) -> None:
        lag = float(lag)
        if not (math.isfinite(lag) and lag > 0):
            raise ValueError(f"lag must be a positive number of seconds, not {lag}")
        self._arm, self.lag, self.interval = arm, lag, interval
        self._last = np.array(arm._rest, dtype=np.float64)
        self._request = 0
        self._future = None
        self.report: StreamReport | None = None

    def _begin(self) -> None:
        pre = self._arm._host.pre
        source = FollowSource(
            self._arm._rest,
            pre.bounds,
            pre.limits_with_bounds(),
            list(pre.plan.limits),
            pre.rate,
            self.lag,
            pre.plan.tension,
            pre.names,
            pre.units,
            pre.rad,
        )
        self._request, self._future = self._arm._host.request("job", (source, math.inf))
        self._arm._motion = self

    # -- as a motion ----------------------------------------------------------------------------

    @property
    def done(self) -> bool:
        """Whether the follower has ended."""
        return self._future.done()

    def wait(self, timeout: float | None = None) -> StreamReport:
        """Wait until the follower has ended (after :meth:`close`); its report.

        Raises
        ------
        TimeoutError, trajgen.stream.MotionFault, trajgen.stream.Stopped
            As :meth:`trajgen.arm.Motion.wait`.
        """
        report, rest = self._future.result(timeout)
        self._arm._rest = rest
        self.report = report
        return report

    # -- targets --------------------------------------------------------------------------------

    def now(self) -> float:
        """The arm's clock (s), the time base of ``push``'s ``t``."""
        return self._arm._host.now()

    def push(self, q: Mapping[str, float] | Sequence[float], t: float | None = None) -> None:
        """A new target.

        Parameters
        ----------
        q : mapping or sequence
            Every joint in order, or ``{name: position}`` (joints left out keep the previous
            target's value), in the file's units.
        t : float, optional
            The target's time on the arm's clock (:meth:`now`); now by default.

        Raises
        ------
        ValueError
            An unknown joint, the wrong number of positions, a value that is not finite.
        """
        names = self._arm.joints.names
        if isinstance(q, Mapping):
            target = self._last.copy()
            for name, value in q.items():
                if name not in names:
                    raise ValueError(f"no joint named {name!r}; the arm's joints are {list(names)}")
                target[names.index(name)] = float(value)
        else:
            target = np.asarray([float(v) for v in q], dtype=np.float64)
            if target.size != len(names):
                raise ValueError(f"{target.size} positions for {len(names)} joints {list(names)}")
        if not np.all(np.isfinite(target)):
            raise ValueError(f"a target must be finite numbers, not {target.tolist()}")
        when = self.now() if t is None else float(t)
        if not math.isfinite(when):
            raise ValueError(f"t must be a finite time, not {t}")
        self._last = target
        self._arm._host.post("push", self._request, (target, when))

    def close(self, wait: bool = True) -> StreamReport | None:
        """No more targets: the arm comes to rest on the last one and holds.

        Parameters
        ----------
        wait : bool
            Wait for that and return the report (else return None at once).
        """
        if self.report is None:
            self._arm._host.post("finish", self._request)
            if wait:
                self.wait()
        return self.report

    def __enter__(self) -> Follower:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.close()
        elif not self.done:  # an error in the caller's loop: rest on the last target anyway
            self._arm._host.post("finish", self._request)
            try:
                self.wait()
            except Exception:
                pass
