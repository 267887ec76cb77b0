"""Fuzzing the UKF's Python entry points: any input gives a status or a clear ValueError/TypeError, never a crash,
and the estimate stays finite with a symmetric positive definite covariance."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from nova.estimation import Ukf, UkfSettings, UkfStatus, VisionNoiseModel

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
reasonable = st.floats(-50, 50, allow_nan=False)
junk = st.one_of(
    st.none(),
    st.text(max_size=3),
    st.lists(floats, max_size=5),
    hnp.arrays(np.float64, hnp.array_shapes(min_dims=0, max_dims=3, max_side=5), elements=floats),
    hnp.arrays(np.int64, st.integers(0, 5), elements=st.integers(-10, 10)),
    st.just(np.array(["a", "b", "c"])),
    st.just(np.array([1 + 2j, 0, 0])),
)
vec3 = st.one_of(hnp.arrays(np.float64, 3, elements=floats), hnp.arrays(np.float64, 3, elements=reasonable), junk)
vec4 = st.one_of(hnp.arrays(np.float64, 4, elements=floats), hnp.arrays(np.float64, 4, elements=reasonable), junk)
times = st.one_of(floats, st.floats(0.0, 1.0))


def fresh():
    s = UkfSettings()
    s.vision_noise_model = VisionNoiseModel.range
    f = Ukf(s)
    f.initialize(0.0, [-8.0, 0.0, 3.0])
    for k in range(1, 21):
        f.predict(k * 0.005, [0.0, 0.0, 9.81], [0.0, 0.0, 0.0])
    return f


def healthy(f):
    P = f.covariance
    assert np.all(np.isfinite(f.p_T)) and np.all(np.isfinite(f.v_T)) and np.all(np.isfinite(f.q_TB))
    assert abs(np.linalg.norm(f.q_TB) - 1.0) < 1e-9
    assert np.all(np.isfinite(P)) and np.allclose(P, P.T, rtol=0, atol=1e-12 * max(1.0, np.abs(P).max()))
    assert np.linalg.eigvalsh(P).min() > 0


def call(fn, *args, **kw):
    try:
        out = fn(*args, **kw)
    except (ValueError, TypeError):
        return None
    assert isinstance(out, UkfStatus)
    return out


@settings(deadline=None, max_examples=150)
@given(t=times, a=vec3, g=vec3)
def test_predict_fuzz(t, a, g):
    f = fresh()
    p0, t0 = f.p_T.copy(), f.time
    st_ = call(f.predict, t, a, g)
    if st_ not in (UkfStatus.applied,):
        np.testing.assert_array_equal(f.p_T, p0)
        assert f.time == t0
    healthy(f)


@settings(deadline=None, max_examples=150)
@given(t=times, z=vec3, cov=st.one_of(st.none(), junk, hnp.arrays(np.float64, (3, 3), elements=floats)),
       rng=st.one_of(st.none(), floats))
def test_update_position_fuzz(t, z, cov, rng):
    f = fresh()
    kw = {}
    if cov is not None:
        kw["covariance"] = cov
    if rng is not None:
        kw["range"] = rng
    call(f.update_position, t, z, **kw)
    healthy(f)


@settings(deadline=None, max_examples=100)
@given(t=times, q=vec4)
def test_update_attitude_fuzz(t, q):
    f = fresh()
    call(f.update_attitude, t, q)
    healthy(f)


@settings(deadline=None, max_examples=100)
@given(t=floats, p=vec3, v=vec3, q=vec4, cov=st.one_of(st.none(), hnp.arrays(np.float64, (18, 18), elements=floats)))
def test_initialize_fuzz(t, p, v, q, cov):
    f = Ukf(UkfSettings())
    try:
        f.initialize(t, p, v_T=v, q_TB=q, covariance=cov)
    except (ValueError, TypeError):
        assert not f.initialized
        return
    healthy(f)
    assert f.predict(f.time + 0.005, [0, 0, 9.81], [0, 0, 0]) == UkfStatus.applied
    healthy(f)


@settings(deadline=None, max_examples=40)
@given(seq=st.lists(st.tuples(st.sampled_from(["imu", "pos", "att"]), st.floats(-0.6, 0.05),
                              hnp.arrays(np.float64, 3, elements=st.floats(-20, 20))), min_size=1, max_size=60))
def test_random_event_sequences_keep_the_filter_healthy(seq):
    f = fresh()
    for kind, dt, v in seq:
        if kind == "imu":
            call(f.predict, f.time + abs(dt) + 1e-4, v + [0, 0, 9.81], v * 0.05)
        elif kind == "pos":
            call(f.update_position, f.time + dt, [-8.0, 0.0, 3.0] + v * 0.1)
        else:
            call(f.update_attitude, f.time + dt, np.concatenate([[1.0], v * 0.01]))
    healthy(f)
    assert f.counters["predictions"] >= 20


def test_non_float_times_are_type_errors():
    f = fresh()
    with pytest.raises(TypeError):
        f.predict("now", [0, 0, 9.81], [0, 0, 0])
    with pytest.raises(TypeError):
        f.update_position(None, [-8, 0, 3])
