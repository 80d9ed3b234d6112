"""The batch engine equals the scalar closed loop, member by member, in every mode.

Each batch mixes initial states, plant models, uncertainty switches, observer laws and
gains, and includes members that diverge (the scalar loop raises NonFiniteError): those
must be marked diverged at the step where the scalar loop raises, and must not change
the other members.
"""

import dataclasses

import numpy as np
import pytest

from ndsmc_core import batch, loop, metrics, params
from ndsmc_core.errors import NonFiniteError

DURATION = 4.0
#: x0 = [2.5, -2.5] diverges under the neural DSMC (issue 9); 40 overflows every mode.
X0S = [(-1.0, 3.0), (2.5, -2.5), (0.3, -0.7), (40.0, 40.0), (-2.5, 2.5), (1.0, 1.0)]


def _member(mode, i):
    x0 = X0S[i % len(X0S)]
    plant = params.PlantParams(model=('improved', 'original')[i % 2], x0=x0,
                               matched=(i % 5 != 4), mismatched=(i % 3 != 2),
                               matched_scale=(1.0, 1.0, 1.5, 0.5)[i % 4],
                               mismatched_scale=(1.0, 2.0)[(i // 4) % 2])
    # the options beyond the paper (start, injection, W projection, derivative bounds)
    # on some members, the paper observer on the others
    extra = ({}, {'start': 'measured', 'eta': 15.0, 'rho': 10.0}, {'injection': 3.0},
             {'w_max': 2.0, 'ghat_dot_max': 5.0, 'ghat_ddot_max': 20.0})[(i // 3) % 4]
    if i % 7 == 5:      # Levant's differentiator for W'' (members 5 and 12)
        extra = dict(extra, derivative='levant', levant_L=(100.0, 10.0)[i // 7])
    obs = params.ObserverParams(law=('lyapunov', 'paper')[(i // 2) % 2],
                                **dict({'eta': (2.0, 1.0, 4.0)[i % 3],
                                        'rho': (3.0, 1.0)[i % 2]}, **extra))
    ctrl = params.ControllerParams(mode=mode, h1=(2.0, 0.5)[(i // 3) % 2],
                                   h2=(0.5, 2.0)[(i // 3) % 2],
                                   v_max=(0.0, 0.0, 50.0)[i % 3])
    return plant, obs, ctrl


def _scalar(plant, obs, ctrl, duration):
    common = params.CommonParams()
    return loop.build(common, plant, obs, ctrl).run(duration)


@pytest.fixture(scope='module', params=params.MODES)
def case(request):
    mode = request.param
    mem = [_member(mode, i) for i in range(14)]
    p = batch.members(*zip(*mem))
    res = batch.simulate(p, DURATION, record=True)
    return mode, mem, res


def test_some_members_diverge_and_some_do_not(case):
    mode, mem, res = case
    assert res.diverged.any() and not res.diverged.all()
    assert res.diverged[3]          # x0 = [40, 40]


def test_each_member_equals_the_scalar_loop(case):
    mode, mem, res = case
    cols = loop.columns_for(mode)
    assert set(res.signals) == set(cols)
    dt = params.DT
    for i, (plant, obs, ctrl) in enumerate(mem):
        if res.diverged[i]:
            k = int(res.diverged_step[i])
            # the scalar loop survives k steps and raises in step k
            with pytest.raises(NonFiniteError):
                _scalar(plant, obs, ctrl, (k + 1) * dt)
            if k == 0:
                continue
            ref = _scalar(plant, obs, ctrl, k * dt)
            n = k
        else:
            ref = _scalar(plant, obs, ctrl, DURATION)
            n = ref['t'].size
        for c in cols:
            np.testing.assert_allclose(res.signals[c][i, :n], ref[c], rtol=1e-9, atol=1e-9,
                                       err_msg=f'member {i} column {c}')


def test_metrics_equal_compute_metrics(case):
    mode, mem, res = case
    keys = batch.METRIC_KEYS
    assert 's1_true_tail_max' in keys and 'y_tail_max' in keys
    for i, (plant, obs, ctrl) in enumerate(mem):
        if res.diverged[i]:
            assert all(np.isnan(res.metrics[k][i]) for k in keys)
            continue
        ref = metrics.compute_metrics(_scalar(plant, obs, ctrl, DURATION), mode,
                                      duration=DURATION, gains=metrics.surface_gains(ctrl))
        for k in keys:
            want = ref[k]
            got = res.metrics[k][i]
            if want is None:
                assert np.isnan(got), (i, k)
            else:
                assert got == pytest.approx(want, rel=1e-9, abs=1e-9), (i, k)


def test_a_member_does_not_depend_on_its_neighbours():
    """The same member alone and inside a batch of diverging ones: identical results."""
    mode = 'dsmc'
    mem = [_member(mode, i) for i in range(6)]
    whole = batch.simulate(batch.members(*zip(*mem)), 2.0)
    for i in (0, 2, 3):
        alone = batch.simulate(batch.members(*zip(mem[i])), 2.0)
        assert alone.diverged[0] == whole.diverged[i]
        for k in batch.METRIC_KEYS:
            np.testing.assert_array_equal(alone.metrics[k][0], whole.metrics[k][i])


def test_mixed_modes_are_refused():
    a = _member('smc', 0)
    b = _member('dsmc', 1)
    with pytest.raises(ValueError, match='one mode'):
        batch.members([a[0], b[0]], [a[1], b[1]], [a[2], b[2]])


def test_switching_functions_match():
    for sw in ('sat', 'tanh'):
        plant, obs, ctrl = _member('dsmc', 0)
        ctrl = dataclasses.replace(ctrl, switching=sw, boundary_layer=0.02)
        res = batch.simulate(batch.members([plant], [obs], [ctrl]), 2.0, record=True)
        ref = _scalar(plant, obs, ctrl, 2.0)
        np.testing.assert_allclose(res.signals['v'][0], ref['v'], rtol=1e-9, atol=1e-9)


def test_chunks_of_members_give_the_same_results(monkeypatch):
    """A batch larger than CHUNK_BYTES runs in chunks: same metrics, flags and signals."""
    mem = [_member('dsmc', i) for i in range(7)]
    p = batch.members(*zip(*mem))
    whole = batch.simulate(p, 1.0, record=True)
    steps = int(round(1.0 / p.dt))
    # room for 3 members' metric columns (14 columns of 8-byte samples)
    monkeypatch.setattr(batch, 'CHUNK_BYTES', 3 * steps * 14 * 8)
    seen = []
    parts = batch.simulate(p, 1.0, progress=lambda done, total: seen.append((done, total)))
    assert seen[-1][0] == seen[-1][1] == 3 * steps      # three chunks: 3 + 3 + 1 members
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)
    np.testing.assert_array_equal(parts.diverged, whole.diverged)
    np.testing.assert_array_equal(parts.diverged_step, whole.diverged_step)
    for k in batch.METRIC_KEYS:
        np.testing.assert_array_equal(parts.metrics[k], whole.metrics[k], err_msg=k)
    monkeypatch.setattr(batch, 'CHUNK_BYTES', 3 * steps * len(loop.columns_for('dsmc')) * 8)
    rec = batch.simulate(p, 1.0, record=True)
    for c in whole.signals:
        np.testing.assert_array_equal(rec.signals[c], whole.signals[c], err_msg=c)
