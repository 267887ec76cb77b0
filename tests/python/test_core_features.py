"""The native module declares its capabilities (nova._core.features); each declared one is really there."""

import numpy as np

import nova._core as core
from nova.control import nmpc_from_config


def test_features_are_a_frozenset_of_names():
    assert isinstance(core.features, frozenset)
    assert core.features and all(isinstance(f, str) and f for f in core.features)


def test_sim_feature_matches_the_sim_submodule():
    # The wheel and the test build include the simulator's kernels (NOVA_BUILD_SIM=ON, the default).
    assert "sim" in core.features
    assert hasattr(core, "sim") and hasattr(core.sim, "pixel_noise_into")


def test_nmpc_obstacle_velocities_feature_is_accepted_by_solve():
    """The declared feature works: solve takes per-point velocities (test_nmpc checks that they change the plan)."""
    assert "nmpc.obstacle_velocities_T" in core.features
    mpc = nmpc_from_config()
    x0 = np.zeros(13)
    x0[6] = 1.0  # q_TB = identity ([w, x, y, z] at 6:10)
    ref = x0.copy()
    ref[0] = 2.0
    res = mpc.solve(x0, ref, np.array([[1.0, 0.5, 0.0]]), obstacle_velocities_T=np.array([[-1.0, 0.0, 0.0]]))
    assert np.isfinite(res.u0).all()
