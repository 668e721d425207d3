"""Strict mode: invariants checked after every observe / receive, and only when switched on."""

import contextvars

import numpy as np
import pytest

from fusion import AngularProfile, icosphere, ring
from fusion.ddf import FusionNode
from fusion.strict import PSD_MAX_SIZE, StrictModeError, active, check_profile


def _obs(p, rng, m=3):
    d = rng.normal(size=(m, 3))
    p.observe(d / np.linalg.norm(d, axis=1, keepdims=True), rng.normal(size=m), 0.5)


def test_the_suite_fixture_is_on_and_counts(fusion_strict):
    assert active() is fusion_strict
    before = fusion_strict.checks
    p = AngularProfile(ring(12))
    rng = np.random.default_rng(0)
    _obs(p, rng)
    p.observe_nodes([1, 2], [0.1, 0.2], 1.0)
    q = p.copy()
    p.fuse(q)
    p.add_sparse([0], [0.0], [0], [1.0])
    assert fusion_strict.checks == before + 4
    assert fusion_strict.psd_checks == fusion_strict.checks - before  # 12 states: PSD checked


@pytest.mark.parametrize(
    ("damage", "msg"),
    [
        (lambda p, k, t: p.data.__setitem__(k, p.data[k] + 1.0), "not symmetric"),
        (lambda p, k, t: p.y.__setitem__(3, np.nan), r"y\[3\] is not finite"),
        (lambda p, k, t: p.data.__setitem__(t, -5.0), "negative diagonal"),
    ],
)
def test_a_broken_profile_is_caught_at_the_next_update(damage, msg):
    p = AngularProfile(ring(10))
    rng = np.random.default_rng(1)
    _obs(p, rng)
    _, is_diag = p.pattern.transpose_map
    off = int(np.flatnonzero(~is_diag)[0])
    diag = int(np.flatnonzero(is_diag)[0])
    damage(p, off, diag)
    with pytest.raises(StrictModeError, match=msg):
        _obs(p, rng)


def test_psd_is_checked_where_cheap():
    p = AngularProfile(ring(10))
    # symmetric, diagonal fine, but indefinite: a large negative off-diagonal pair
    tpos, is_diag = p.pattern.transpose_map
    k = int(np.flatnonzero(~is_diag)[0])
    p.data[k] = p.data[tpos[k]] = -50.0
    with pytest.raises(StrictModeError, match="not positive semi-definite"):
        p.observe_nodes([0], [1.0], 1.0)
    big = AngularProfile(icosphere(4))  # 2562 states: only the cheap checks
    assert big.size > PSD_MAX_SIZE and check_profile(big) is False


def test_node_receive_is_checked():
    mesh = ring(8)
    a, b = FusionNode(0, mesh, neighbours=[1]), FusionNode(1, mesh, neighbours=[0])
    a.observe(5, [1.0, 0.0, 0.0], [2.0], 0.1)
    msgs = a.outbox()
    b.receive(msgs[0].to_bytes())
    b._objects[5].t_data[0] += 1.0  # break Y = prior + T at the receiver
    a.observe(5, [0.0, 1.0, 0.0], [2.0], 0.1)
    with pytest.raises(StrictModeError, match=r"node 1, object 5: Y is not prior \+ tree"):
        b.receive(a.outbox()[0].to_bytes())


def test_off_outside_strict_mode():
    def run():
        assert active() is None
        p = AngularProfile(ring(10))
        p.data[1] += 1.0  # asymmetric, but nobody checks
        p.observe_nodes([0], [1.0], 1.0)
        return True

    assert contextvars.Context().run(run)
