"""The central reference: every observation of the run fused in one place.

:class:`CentralFusion` is a run observer. It builds, from the same frames the vehicles' nodes
fuse, one profile per object with every vehicle's observations (what a central fusion centre
would hold: the DDF nodes must agree with it on a tree network) and each vehicle's own
contribution (what its node observed itself).
"""

from __future__ import annotations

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
    """

    def __init__(self) -> None:
        self.central: dict[int, AngularProfile] = {}
        self.own: dict[tuple[str, int], AngularProfile] = {}
        self._method = "barycentric"
        self._template: AngularProfile | None = None
        self._profiled: set[int] = set()

    def on_start(self, plan: RunPlan) -> None:
        fz = plan.fusion
        self._template = AngularProfile(plan.mesh, 1, rc=fz.rc, rc_scaling=fz.rc_scaling)
        self._method = fz.observation
        self._profiled = set(plan.profiled)

    def on_frame(self, frame: CameraFrame) -> None:
        for oid, (d, z, r) in fusable_batches(frame.observations, self._profiled).items():
            for key, store in ((oid, self.central), ((frame.vehicle, oid), self.own)):
                if key not in store:
                    store[key] = self._template.copy()
                store[key].observe(d, z, r, method=self._method)
