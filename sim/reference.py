"""The central reference: every observation of the run fused in one place.

:class:`CentralFusion` is a run observer. It builds, from the same frames the vehicles' nodes
fuse, one profile per object with every vehicle's observations (what a central fusion centre
would hold: the DDF nodes must agree with it on a tree network) and each vehicle's own
contribution (what its node observed itself).

The observations are collected frame by frame and fused in one batch per profile when the
profiles are first read (:attr:`CentralFusion.central` / :attr:`CentralFusion.own`): the
information filter is additive, so the result is that of fusing frame by frame within rounding,
and the run's frame loop does not pay for a second and third fusion of every observation.
"""

from __future__ import annotations

import numpy as np

from fusion import AngularProfile
from sim.chain import CameraFrame, fusable_batches
from sim.plan import RunPlan
from sim.runner import NullObserver


class CentralFusion(NullObserver):
    """Observer keeping the central reference profiles.

    Attributes
    ----------
    central : dict of int -> AngularProfile
        Object id -> profile of every observation.
    own : dict of (str, int) -> AngularProfile
        (vehicle id, object id) -> profile of that vehicle's observations.
    pixel_area : dict of (str, int) -> float
        (vehicle id, object id) -> the median pixel area of that vehicle's fused observations
        (what the pass bias's size law is evaluated at, :func:`sim.evaluate.pass_bias_sd`).
    """

    def __init__(self) -> None:
        self._central: dict[int, AngularProfile] = {}
        self._own: dict[tuple[str, int], AngularProfile] = {}
        self._method = "barycentric"
        self._template: AngularProfile | None = None
        self._profiled: set[int] = set()
        #: (vehicle, object id) -> the (directions, z, R) batches not yet fused, frame order.
        self._pending: dict[tuple[str, int], list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
        self._order: list[tuple[str, int]] = []
        #: (vehicle, object id) -> the pixel areas of its fused observations, frame order.
        self._pixels: dict[tuple[str, int], list[np.ndarray]] = {}

    def on_start(self, plan: RunPlan) -> None:
        fz = plan.fusion
        self._template = AngularProfile(plan.mesh, 1, rc=fz.rc, rc_scaling=fz.rc_scaling,
                                        trend=fz.trend)  # type: ignore[arg-type]
        self._method = fz.observation
        self._profiled = set(plan.profiled)

    def on_frame(self, frame: CameraFrame) -> None:
        for oid, batch in fusable_batches(frame.observations, self._profiled).items():
            key = (frame.vehicle, oid)
            if key not in self._pending:
                self._pending[key] = []
                if key not in self._own:
                    self._order.append(key)
            self._pending[key].append(batch[:3])
            self._pixels.setdefault(key, []).append(batch[3])

    def _fuse_pending(self) -> None:
        """Fuse the collected observations: per object in the order its profiles first got
        one, each vehicle's batch into the central and the vehicle's own profile."""
        if not self._pending:
            return
        for key in self._order:
            parts = self._pending.pop(key, None)
            if not parts:
                continue
            d, z, r = (np.concatenate([p[i] for p in parts]) for i in range(3))
            for k, store in ((key[1], self._central), (key, self._own)):
                if k not in store:
                    store[k] = self._template.copy()
                store[k].observe(d, z, r, method=self._method)

    @property
    def central(self) -> dict[int, AngularProfile]:
        """Object id -> profile of every observation (fused on first read)."""
        self._fuse_pending()
        return self._central

    @property
    def own(self) -> dict[tuple[str, int], AngularProfile]:
        """(vehicle id, object id) -> profile of that vehicle's observations."""
        self._fuse_pending()
        return self._own

    @property
    def pixel_area(self) -> dict[tuple[str, int], float]:
        """(vehicle id, object id) -> median pixel area of that vehicle's fused observations."""
        return {k: float(np.median(np.concatenate(v))) for k, v in self._pixels.items()}
