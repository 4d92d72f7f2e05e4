import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.smoothing import alpha_beta_smooth


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), speed=st.floats(20, 300), noise=st.floats(1, 6))
def test_reduces_jitter_with_bounded_lag(seed, speed, noise):
    rng = np.random.default_rng(seed)
    n = 300
    t = np.cumsum(np.r_[0, rng.uniform(0.025, 0.045, n - 1)])  # 22..40 FPS, irregular
    truth = np.column_stack([speed * t, 200 + 40 * np.sin(t)])
    noisy = truth + rng.normal(0, noise, truth.shape)
    out = alpha_beta_smooth(t, noisy, alpha=0.7)
    tail = slice(60, None)  # after the start-up transient
    # jitter: sample-to-sample roughness (second differences) drops clearly
    rough_in = np.linalg.norm(np.diff(noisy[tail] - truth[tail], 2, axis=0), axis=1).mean()
    rough_out = np.linalg.norm(np.diff(out[tail] - truth[tail], 2, axis=0), axis=1).mean()
    assert rough_out < 0.8 * rough_in
    # lag: the error stays bounded (a g-h filter tracks a ramp without steady-state error)
    err = np.linalg.norm(out[tail] - truth[tail], axis=1)
    assert err.mean() < 2.0 * noise + 2.0


def test_uses_real_time_steps():
    # a constant-velocity pen sampled at irregular times: a filter that ignored dt would lag
    rng = np.random.default_rng(1)
    t = np.cumsum(np.r_[0, rng.uniform(0.01, 0.1, 399)])
    x = 100.0 * t
    out = alpha_beta_smooth(t, x)
    assert np.abs(out[100:] - x[100:]).max() < 1e-6
    naive = alpha_beta_smooth(np.arange(400) / 30.0, x)  # wrong clock
    assert np.abs(naive[100:] - x[100:]).max() > 1.0


def test_duplicate_timestamps_and_shapes():
    t = np.array([0.0, 0.1, 0.1, 0.2, 0.3])
    v = np.array([[0, 0], [1, 1], [1, 1], [2, 2], [3, 3]], float)
    out = alpha_beta_smooth(t, v)
    assert out.shape == v.shape and np.isfinite(out).all()
    assert out[0].tolist() == [0.0, 0.0]
    one_d = alpha_beta_smooth(t, v[:, 0])
    assert np.allclose(one_d, out[:, 0])
