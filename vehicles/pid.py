"""A PID controller object that persists across control steps, with anti-windup."""

from __future__ import annotations

import math

from vehicles.errors import VehicleValueError


class PID:
    """Proportional-integral-derivative controller with output limits and anti-windup.

    The integrator is clamped to ``i_limit`` and frozen (conditional integration) while the
    output is saturated in the direction the error would push it further.

    Parameters
    ----------
    kp, ki, kd : float
        Gains (output units per error unit, per error unit-second, per error unit per second).
    out_min, out_max : float
        Output limits.
    i_limit : float, optional
        Limit on the magnitude of the integral term (output units); default the output span.
    """

    __slots__ = ("i_limit", "integral", "kd", "ki", "kp", "out_max", "out_min")

    def __init__(
        self,
        kp: float,
        ki: float = 0.0,
        kd: float = 0.0,
        out_min: float = -math.inf,
        out_max: float = math.inf,
        i_limit: float | None = None,
    ) -> None:
        if not out_min < out_max:
            raise VehicleValueError(
                f"PID out_min must be < out_max, got out_min={out_min}, out_max={out_max}"
            )
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        self.out_min, self.out_max = float(out_min), float(out_max)
        span = self.out_max - self.out_min
        self.i_limit = (
            float(i_limit) if i_limit is not None else (span if math.isfinite(span) else math.inf)
        )
        self.integral = 0.0  # the integral term in output units (ki already applied)

    def reset(self, integral: float = 0.0) -> None:
        """Set the integral term (output units), e.g. to a trim value."""
        self.integral = max(-self.i_limit, min(self.i_limit, float(integral)))

    def update(self, error: float, dt: float, rate: float = 0.0, feedforward: float = 0.0) -> float:
        """One control step.

        Parameters
        ----------
        error : float
            Set point minus measurement.
        dt : float
            Step (s).
        rate : float
            Time derivative of the *error* (e.g. minus a measured rate), used by ``kd``.
        feedforward : float
            Added to the output before saturation.

        Returns
        -------
        float
            Saturated output.
        """
        base = feedforward + self.kp * error + self.kd * rate
        integral = self.integral
        unsat = base + integral
        inc = self.ki * error * dt
        if not ((unsat >= self.out_max and inc > 0.0) or (unsat <= self.out_min and inc < 0.0)):
            integral += inc
            lim = self.i_limit
            if integral > lim:
                integral = lim
            elif integral < -lim:
                integral = -lim
            self.integral = integral
        out = base + integral
        if out > self.out_max:
            return self.out_max
        if out < self.out_min:
            return self.out_min
        return out
