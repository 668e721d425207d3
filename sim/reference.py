"""The central reference: every observation of the run fused in one place.

:class:`CentralFusion` is a run observer. It builds, from the same frames the vehicles' nodes
fuse, one profile per object with every vehicle's observations (what a central fusion centre
would hold: the DDF nodes must agree with it on a tree network) and each vehicle's own
contribution (what its node observed itself).

The observations are collected frame by frame and fused in one batch per profile when the
profiles are first read (:attr:`CentralFusion.central` / :attr:`CentralFusion.own`): the
information filter is additive, so the result is that of fusing frame by frame within rounding,
and the run's frame loop does not pay for a second and third fusion of every observation.

With ``fusion.pass_bias = "calibrated"`` it also keeps each vehicle's *bias information*
(:attr:`CentralFusion.bias_info`): the information vector of its observations of an object with
each value ``z_i`` replaced by ``s(A_i) z_i`` (:func:`bias_information`, ``s`` the camera's
calibrated pass-bias sd at the observation's pixel area). A pass bias ``b_i = u s(A_i)``, ``u ~
N(0, 1)`` one per (object, vehicle), moves the estimate by exactly ``u P y_s``: the considered
source (:func:`fusion.consider_bias`) is ``(y_s, 1)``.

With ``fusion.direction_bias = "calibrated"`` it keeps each vehicle's *direction information*
(:attr:`CentralFusion.direction_info`, :func:`direction_information`): a camera's calibration
measured the share ``f`` of a view's variance that every view from the same direction repeats
(:class:`sensors.obsmodel.DirectionShare`). That part is a field of unit biases ``xi_k ~ N(0,
1)``, one per (object, vehicle, node ``k``); observation ``i``, spread onto its cell's nodes with
weights ``w_ik``, carries ``g_i sum_k w_ik xi_k`` with ``g_i = sqrt(f R_i) / |w_i|`` (so that its
variance is ``f R_i``). Node ``k``'s bias moves the estimate by ``xi_k P y_k`` with ``y_k =
sum_i H_i^T R_i^-1 g_i w_ik``: each ``(y_k, 1)`` is a considered source.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from fusion import AngularProfile, FusionValueError
from fusion.observation import resolve_method
from sim.chain import CameraFrame, fusable_batches
from sim.plan import RunPlan
from sim.runner import NullObserver


def reference_template(plan: RunPlan) -> AngularProfile:
    """An empty profile with the run's prior (mesh, rc, its scaling and the trend): what every
    reference profile starts from."""
    fz = plan.fusion
    return AngularProfile(plan.mesh, 1, rc=fz.rc, rc_scaling=fz.rc_scaling,
                          trend=fz.trend)  # type: ignore[arg-type]


def bias_information(template: AngularProfile, directions: np.ndarray, z: np.ndarray,
                     r: np.ndarray, scale: np.ndarray, method: str) -> np.ndarray:
    """The information vector of observations whose values are scaled, ``sum_i H_i^T R_i^-1
    (scale_i z_i)``.

    Parameters
    ----------
    template : AngularProfile
        An empty profile of the run's mesh (:func:`reference_template`; its prior does not enter).
    directions : (m, 3) float
    z, r : (m,) float
        The observations' values and variances, as fused.
    scale : (m,) float
        Each observation's relative pass-bias sd ``s(A_i)``.
    method : str
        The run's observation model (``fusion.observation``).

    Returns
    -------
    (N n,) float
    """
    prof = template.copy()
    prof.observe(directions, np.asarray(z) * np.asarray(scale), r, method=method)
    return prof.y.copy()


def direction_information(template: AngularProfile, directions: np.ndarray, r: np.ndarray,
                          frac: float, method: str) -> sp.csc_matrix:
    """The information vectors of the direction biases (module notes), as matrix columns.

    Parameters
    ----------
    template : AngularProfile
        An empty profile of the run's mesh with one component (:func:`reference_template`).
    directions : (m, 3) float
    r : (m,) float
        The observations' variances, as fused (each finite and > 0).
    frac : float
        The share ``f`` of each variance one direction repeats, in [0, 1]
        (:meth:`sensors.obsmodel.AreaModel.direction_frac`).
    method : str
        The run's observation model (``fusion.observation``).

    Returns
    -------
    (N, N) scipy.sparse.csc_matrix
        Column ``k`` is ``y_k``, node ``k``'s bias information; columns of nodes no
        observation touches are empty. Sums over batches of one source add.

    Raises
    ------
    FusionValueError
        A template with more than one component, ``frac`` outside [0, 1], or a variance not
        finite and > 0 (its index and value named); a bad direction as
        :meth:`fusion.AngularProfile.observe`.
    """
    mesh = template.mesh
    if template.n != 1:
        raise FusionValueError(f"direction_information: the template has {template.n} "
                               "components, expected 1 (an area profile)")
    f = float(frac)
    if not (math.isfinite(f) and 0.0 <= f <= 1.0):
        raise FusionValueError(f"direction_information: frac={frac!r}, expected 0 <= frac <= 1")
    r = np.asarray(r, dtype=np.float64).reshape(-1)
    bad = np.flatnonzero(~(np.isfinite(r) & (r > 0)))
    if bad.size:
        raise FusionValueError(f"direction_information: r[{int(bad[0])}]={float(r[bad[0]])!r}, "
                               "expected finite > 0")
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    if len(d) != r.size:
        raise FusionValueError(f"direction_information: {len(d)} directions for {r.size} "
                               "variances")
    if resolve_method(mesh, method) == "nearest":
        nodes, w = mesh.nearest(d)[:, None], np.ones((len(d), 1))
    else:
        cell, w = mesh.locate(d)
        nodes = mesh.cells[cell]
    g = np.sqrt(f * r) / np.linalg.norm(w, axis=1) / r
    vals = g[:, None, None] * w[:, :, None] * w[:, None, :]
    rows = np.broadcast_to(nodes[:, :, None], vals.shape).ravel()
    cols = np.broadcast_to(nodes[:, None, :], vals.shape).ravel()
    m = sp.csc_matrix((vals.ravel(), (rows, cols)), shape=(mesh.N, mesh.N))
    m.eliminate_zeros()  # f = 0: no column, no considered source
    return m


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
        (:func:`sim.evaluate.pass_bias_sd` reports the sd there).
    bias_info : dict of (str, int) -> (N n,) ndarray
        With ``fusion.pass_bias = "calibrated"``: (vehicle id, object id) -> that vehicle's bias
        information (module notes); empty otherwise.
    direction_info : dict of (str, int) -> (N, N) scipy.sparse.csc_matrix
        With ``fusion.direction_bias = "calibrated"``: (vehicle id, object id) -> that
        vehicle's direction information (:func:`direction_information`); empty otherwise.
    """

    def __init__(self) -> None:
        self._central: dict[int, AngularProfile] = {}
        self._own: dict[tuple[str, int], AngularProfile] = {}
        self._method = "barycentric"
        self._template: AngularProfile | None = None
        self._profiled: set[int] = set()
        #: (vehicle, object id) -> the (directions, z, R, pixel area) batches not yet fused,
        #: frame order.
        self._pending: dict[tuple[str, int], list[tuple[np.ndarray, ...]]] = {}
        self._order: list[tuple[str, int]] = []
        #: (vehicle, object id) -> the pixel areas of its observations fused so far.
        self._pixels: dict[tuple[str, int], list[np.ndarray]] = {}
        #: vehicle -> its camera's area model, and object id -> kind (with a pass bias)
        self._models: dict = {}
        self._kinds: dict[int, str] = {}
        self._bias: dict[tuple[str, int], np.ndarray] = {}
        self._direction: dict[tuple[str, int], sp.csc_matrix] = {}
        self._pass_bias = self._direction_bias = False

    def on_start(self, plan: RunPlan) -> None:
        self._template = reference_template(plan)
        self._method = plan.fusion.observation
        self._profiled = set(plan.profiled)
        self._pass_bias = plan.fusion.pass_bias != "none"
        self._direction_bias = plan.fusion.direction_bias != "none"
        if self._pass_bias or self._direction_bias:
            from sim.calibrate import area_model_for

            self._models = {v.name: area_model_for(v.camera) for v in plan.vehicles}
            self._kinds = {oid: plan.field.by_id(oid).shape.kind for oid in plan.profiled}

    def on_frame(self, frame: CameraFrame) -> None:
        for oid, batch in fusable_batches(frame.observations, self._profiled).items():
            key = (frame.vehicle, oid)
            if key not in self._pending:
                self._pending[key] = []
                if key not in self._own:
                    self._order.append(key)
            self._pending[key].append(batch)

    def _fuse_pending(self) -> None:
        """Fuse the collected observations: per object in the order its profiles first got
        one, each vehicle's batch into the central and the vehicle's own profile."""
        if not self._pending:
            return
        for key in self._order:
            parts = self._pending.pop(key, None)
            if not parts:
                continue
            d, z, r, px = (np.concatenate([p[i] for p in parts]) for i in range(4))
            self._pixels.setdefault(key, []).append(px)
            for k, store in ((key[1], self._central), (key, self._own)):
                if k not in store:
                    store[k] = self._template.copy()
                store[k].observe(d, z, r, method=self._method)
            if self._pass_bias:
                s = self._models[key[0]].pass_bias_sd(self._kinds[key[1]], px)
                y = bias_information(self._template, d, z, r, s, self._method)
                self._bias[key] = self._bias[key] + y if key in self._bias else y
            if self._direction_bias:
                f = self._models[key[0]].direction_frac(self._kinds[key[1]])
                m = direction_information(self._template, d, r, f, self._method)
                self._direction[key] = self._direction[key] + m if key in self._direction else m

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
        """(vehicle id, object id) -> median pixel area of that vehicle's fused observations
        (fused on first read)."""
        self._fuse_pending()
        return {k: float(np.median(np.concatenate(v))) for k, v in self._pixels.items()}

    @property
    def bias_info(self) -> dict[tuple[str, int], np.ndarray]:
        """(vehicle id, object id) -> bias information (module notes; fused on first read)."""
        self._fuse_pending()
        return self._bias

    @property
    def direction_info(self) -> dict[tuple[str, int], sp.csc_matrix]:
        """(vehicle id, object id) -> direction information (module notes; fused on first
        read)."""
        self._fuse_pending()
        return self._direction
