"""Continuous batching (`integrate.loops.queued`): every queued point equals that point run alone, to rounding."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxgear as jg
from jaxgear.studies.sweep import modes


def _alone(model, x, i, steps, transient, n_record, lyapunov):
    one = {k: v[i : i + 1] for k, v in x.items()}
    return modes.lane_points(model, None, n_record, 1, (), one, jnp.zeros((1, 40)), jnp.zeros(1), jnp.ones(1, bool),
                             int(steps[i]), int(transient[i]), lyapunov=lyapunov)[0]


@pytest.mark.parametrize("lyapunov", [False, True])
def test_every_queued_point_equals_it_alone(lyapunov):
    """7 points of 5 step counts and transients (one with none) through 3 lanes, 2 padding entries never run."""
    model = jg.TwoSpeed(gear=2)
    rpm = np.array([1500.0, 2500.0, 3200.0, 17000.0, 9000.0, 1200.0, 6000.0, 6000.0, 6000.0])
    steps = np.asarray(model.default_steps({"rpm": rpm}))
    transient = np.array([3, 5, 0, 4, 2, 1, 3, 0, 0])
    count, n_record = 7, 3
    x = dict(rpm=jnp.asarray(rpm), value=jnp.zeros(rpm.size))
    got = modes.queue_points(model, None, n_record, (), x, jnp.asarray(steps), jnp.asarray(transient), count, 3,
                             lyapunov=lyapunov)
    for i in range(count):
        want = _alone(model, x, i, steps, transient, n_record, lyapunov)
        pairs = [(got.poincare, want.poincare), (got.poincare_rate, want.poincare_rate),
                 (got.moments.maximum, want.moments.maximum), (got.moments.minimum, want.moments.minimum),
                 (got.moments.mean, want.moments.mean), (got.moments.mean_square, want.moments.mean_square)]
        if lyapunov:
            pairs.append((got.log_stretch, want.log_stretch))
        for a, b in pairs:
            np.testing.assert_allclose(a[i], b[0], rtol=0, atol=1e-11 * max(1.0, float(jnp.abs(b).max())), err_msg=str(i))
        assert bool(got.moments.finite[i]) == bool(want.moments.finite[0])
    assert not np.asarray(got.moments.finite[count:]).any()  # padding: never run
