"""The consistency noise learnt at the end of a run (scenario ``fusion.rc = "auto"``).

All fusion nodes must share one consistency prior (DDF common knowledge, see
:mod:`fusion.evidence`). So, per profiled object, the rc is chosen by type-II maximum likelihood
(:func:`fusion.choose_rc`) on the *fused* information: the first vehicle's node, whose tree-fused
profile equals the central one once the network is quiet. That shared rc then replaces the
prior of every profile of the object (each node's, the central reference's and each vehicle's
own contribution) by :func:`fusion.replace_prior`, before scoring and saving. Each node's own
choice and the central reference's are reported beside it (they agree when the network
settled), with the central reference's ``noise_ratio`` (its observation statistics are known;
the nodes' information arrived through DDF messages).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from fusion import AngularProfile, FusionError, RcChoice, choose_rc, replace_prior

if TYPE_CHECKING:
    from sim.plan import RunPlan
    from sim.reference import CentralFusion
    from sim.runner import RunResult


@dataclass(frozen=True)
class LearntRc:
    """The run's profiles with the learnt shared rc, and what was learnt.

    Attributes
    ----------
    fused : dict of str -> AngularProfile
        Object id -> the fused profile (first vehicle's node), prior replaced.
    profiles : dict of str -> dict of str -> AngularProfile
        Vehicle id -> object id -> that node's fused profile, prior replaced.
    central : dict of int -> AngularProfile
        Object integer id -> the central reference, prior replaced.
    own : dict of (str, int) -> AngularProfile
        (vehicle id, object integer id) -> that vehicle's own contribution, prior replaced.
    choices : dict of str -> RcChoice
        Object id -> the choice on the fused profile.
    reports : dict of str -> dict
        Object id -> ``summary.json`` entry ``rc_auto`` (JSON-serialisable).
    """

    fused: dict[str, AngularProfile]
    profiles: dict[str, dict[str, AngularProfile]]
    central: dict[int, AngularProfile]
    own: dict[tuple[str, int], AngularProfile]
    choices: dict[str, RcChoice]
    reports: dict[str, dict[str, Any]]


def _choose(profile: AngularProfile) -> tuple[RcChoice | None, str | None]:
    try:
        return choose_rc(profile), None
    except FusionError as exc:  # not observable, or too few observations
        return None, str(exc)


def learn_rc(plan: RunPlan, result: RunResult, reference: CentralFusion) -> LearntRc:
    """Choose each object's rc on its fused information and give it to every profile of it.

    Parameters
    ----------
    plan : RunPlan
    result : RunResult
        Every node's fused profiles (not modified).
    reference : CentralFusion
        The central reference and the vehicles' own contributions (not modified).

    Returns
    -------
    LearntRc
        Objects whose fused profile cannot be estimated keep the starting rc; their report
        says why (``error``).
    """
    fused = dict(result.fused)
    profiles = {v: dict(p) for v, p in result.profiles.items()}
    central = dict(reference.central)
    own = dict(reference.own)
    choices: dict[str, RcChoice] = {}
    reports: dict[str, dict[str, Any]] = {}
    for oid, name in plan.profiled.items():
        prof = fused.get(name)
        if prof is None:
            continue
        choice, error = _choose(prof)
        report: dict[str, Any] = {"start_rc": plan.fusion.rc}
        if choice is None:
            reports[name] = {**report, "error": error}
            continue
        choices[name] = choice
        report.update(choice.summary())
        by_node = {}
        for v, per in profiles.items():
            if name in per:
                c, err = _choose(per[name])
                by_node[v] = c.rc if c is not None else err
                per[name] = replace_prior(per[name], choice.rc)
        report["rc_by_node"] = by_node
        if oid in central:
            c, err = _choose(central[oid])
            report["rc_central"] = c.rc if c is not None else err
            report["noise_ratio_central"] = None if c is None else c.noise_ratio
            central[oid] = replace_prior(central[oid], choice.rc)
        for key in [k for k in own if k[1] == oid]:
            own[key] = replace_prior(own[key], choice.rc)
        fused[name] = replace_prior(prof, choice.rc)
        reports[name] = report
    return LearntRc(fused, profiles, central, own, choices, reports)
