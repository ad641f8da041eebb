"""Where a run put the piston on an end stop of the cylinder.

The plant's end stops at x = 0 and x = L are inelastic (fmu_src/hydraulic_axis/model.c): a substep that crosses
a stop ends with the piston exactly at the stop and at rest. A sample counts as on a stop when x is within
CONTACT_TOLERANCE of it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: A sample with x <= CONTACT_TOLERANCE or x >= L - CONTACT_TOLERANCE is on the lower or upper end stop [m].
CONTACT_TOLERANCE = 1e-9


@dataclass(frozen=True)
class EndStopContact:
    """Time a run spent on each end stop and when it first touched one."""

    lower_time: float      # samples on the lower stop (x = 0) times the sample period [s]
    upper_time: float      # samples on the upper stop (x = L) times the sample period [s]
    first_contact: float   # time of the first sample on either stop [s]; NaN if the piston never touched one
    distance_after: float = float("nan")  # largest distance of x from the first-touched stop, from the first
                                          # contact to the end of the run [m]; NaN if never touched

    @property
    def touched(self) -> bool:
        """True if the piston was on an end stop at least at one sample."""
        return not math.isnan(self.first_contact)

    def describe(self) -> str:
        """One phrase, e.g. 'first on an end stop at t = 0.169 s, on the lower end stop (x = 0) for 0.411 s in
        all; from the first contact to the end x stays within 2 mm of that stop'; '' if never touched."""
        if not self.touched:
            return ""
        parts = [f"the {side} end stop ({where}) for {time:.3g} s" for side, where, time in
                 (("lower", "x = 0", self.lower_time), ("upper", "x = L", self.upper_time)) if time > 0]
        return (f"first on an end stop at t = {self.first_contact:.3g} s, on " + " and ".join(parts)
                + f" in all; from the first contact to the end x stays within {1e3 * self.distance_after:.3g} mm "
                "of that stop")


def end_stop_contact(t: np.ndarray, x: np.ndarray, stroke: float) -> EndStopContact:
    """Samples of x on the lower (x <= CONTACT_TOLERANCE) and upper (x >= stroke - CONTACT_TOLERANCE) stop, each
    count times the sample period t[1] - t[0]; the first such sample's time; and from that sample on, the largest
    distance of x from the stop touched there."""
    if len(t) < 2:
        return EndStopContact(0.0, 0.0, math.nan)
    dt = float(t[1] - t[0])
    lower = x <= CONTACT_TOLERANCE
    upper = x >= stroke - CONTACT_TOLERANCE
    on = np.flatnonzero(lower | upper)
    if on.size == 0:
        return EndStopContact(float(np.count_nonzero(lower)) * dt, float(np.count_nonzero(upper)) * dt, math.nan)
    first = int(on[0])
    after = x[first:] if lower[first] else stroke - x[first:]
    return EndStopContact(lower_time=float(np.count_nonzero(lower)) * dt,
                          upper_time=float(np.count_nonzero(upper)) * dt,
                          first_contact=float(t[first]), distance_after=float(np.max(np.abs(after))))
