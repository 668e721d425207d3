"""Python autopilot: roll, pitch and airspeed inner loops, turn coordination, altitude hold.

The PID objects are created once and persist (integrators carry over between control steps);
every integrator has anti-windup (see :class:`vehicles.pid.PID`).
"""

from __future__ import annotations

import math

from vehicles.aircraft import AutopilotGains
from vehicles.pid import PID

G0 = 9.80665


class Autopilot:
    """Inner and outer loops of a fixed-wing autopilot.

    Parameters
    ----------
    gains : AutopilotGains
    max_bank : float
        Bank command limit (rad).
    protect_speed : float, optional
        Envelope protection (m/s), e.g. 1.1 x the stall speed: the bank is limited so that the
        stall speed at the load factor, ``protect_speed sqrt(1 / cos(phi))``, stays below the
        airspeed; below ``protect_speed`` the pitch command is nose-down in proportion to the
        deficit; airspeed commands below ``1.15 protect_speed`` are raised to it.
    """

    def __init__(
        self, gains: AutopilotGains, max_bank: float, protect_speed: float | None = None
    ) -> None:
        g = gains
        self.gains = g
        self.max_bank = float(max_bank)
        self.protect_speed = float(protect_speed) if protect_speed else 0.0
        self.roll = PID(g.roll_kp, g.roll_ki, g.roll_kd, -g.max_aileron, g.max_aileron, 0.3)
        self.pitch = PID(g.pitch_kp, g.pitch_ki, g.pitch_kd, -g.max_elevator, g.max_elevator, 0.8)
        self.alt = PID(g.alt_kp, g.alt_ki, g.alt_kd, -g.max_pitch, g.max_pitch, 0.15)
        self.speed = PID(g.speed_kp, g.speed_ki, 0.0, 0.0, 1.0, 1.0)

    def preload(self, elevator: float, throttle: float, pitch: float, aileron: float = 0.0) -> None:
        """Start the integrators at a trim (autopilot sign conventions: elevator nose-up
        positive, aileron roll-right positive; throttle 0..1; pitch rad)."""
        self.pitch.reset(elevator)
        self.speed.reset(throttle)
        self.alt.reset(pitch)
        self.roll.reset(aileron)

    def update(
        self,
        dt: float,
        bank_cmd: float,
        alt_cmd: float,
        speed_cmd: float,
        phi: float,
        theta: float,
        p: float,
        q: float,
        r: float,
        alt: float,
        climb_rate: float,
        airspeed: float,
        beta: float,
        climb_cmd: float = 0.0,
    ) -> tuple[float, float, float, float]:
        """One control step; returns ``(aileron, elevator, rudder, throttle)`` in the *model's*
        normalised command conventions (signs applied). ``climb_cmd`` (m/s) is the rate at
        which ``alt_cmd`` moves (a climb or descent between legs): the climb-rate damping acts
        on the climb-rate error and the flight-path angle ``climb_cmd / V`` is fed forward to
        the pitch command, so the integrator does not wind up on a ramp."""
        g = self.gains
        v = max(airspeed, 1.0)
        lim = self.max_bank
        vp = self.protect_speed
        if vp > 0.0:
            c = (vp / v) ** 2
            lim = min(lim, math.acos(c)) if c < 1.0 else 0.0
        phi_c = max(-lim, min(lim, bank_cmd))
        # steady-turn body rates (coordinated, level): yaw rate psi_dot = g tan(phi) / V
        psi_dot = G0 * math.tan(phi) / v
        q_turn = psi_dot * math.sin(phi) * math.cos(theta)
        r_turn = psi_dot * math.cos(phi) * math.cos(theta)
        # altitude -> pitch (the integrators supply the extra alpha of a turn); envelope
        # protection: no nose-up command below the protection speed
        if climb_cmd:
            theta_c = self.alt.update(alt_cmd - alt, dt, rate=climb_cmd - climb_rate,
                                      feedforward=math.asin(max(-0.5, min(0.5, climb_cmd / v))))
        else:
            theta_c = self.alt.update(alt_cmd - alt, dt, rate=-climb_rate)
        if v < vp:
            theta_c = min(theta_c, -0.05 * (vp - v))
        elev = self.pitch.update(theta_c - theta, dt, rate=-(q - q_turn))
        ail = self.roll.update(phi_c - phi, dt, rate=-p)
        rud = g.beta_k * beta - g.yaw_damp * (r - r_turn)
        rud = max(-g.max_rudder, min(g.max_rudder, rud))
        if speed_cmd < 1.15 * vp:
            speed_cmd = 1.15 * vp  # never command a speed close to the stall
        thr = self.speed.update(speed_cmd - airspeed, dt)
        return g.aileron_sign * ail, g.elevator_sign * elev, g.rudder_sign * rud, thr
