"""Shared fixtures: small systems used across the test modules."""

import os

import numpy as np
import pytest
from hypothesis import settings

# Property tests: 60 examples each in the fast suite, 1000 in the slow one.
settings.register_profile("fast", max_examples=60, deadline=None)
settings.register_profile("stress", max_examples=1000, deadline=None)


def pytest_configure(config):
    marks = config.getoption("markexpr", "") or ""
    settings.load_profile("stress" if "slow" in marks and "not slow" not in marks else "fast")
    # pytest-xdist runs a worker per CPU already: one pair-kernel thread each
    # (the tests of the threads pass ``threads=`` explicitly)
    if os.environ.get("PYTEST_XDIST_WORKER"):
        os.environ.setdefault("OMP_NUM_THREADS", "1")

from trajrisk.plans import Plan
from trajrisk.models import ground_robot
from trajrisk.systems import LinearGaussianSystem


def double_integrator(T: int, seed: int = 0) -> tuple[LinearGaussianSystem, Plan]:
    """A time-varying 4-state double integrator in the plane.

    State [position (2), velocity (2)], time steps dt_t varying in [0.05, 0.15],
    C measures position only, position = first two states.
    """
    rng = np.random.default_rng(seed)
    dt = rng.uniform(0.05, 0.15, size=T)
    I2 = np.eye(2)
    A = np.zeros((T, 4, 4))
    B = np.zeros((T, 4, 2))
    W = np.zeros((T, 4, 4))
    for t, h in enumerate(dt):
        A[t] = np.block([[I2, h * I2], [0 * I2, I2]])
        B[t] = np.vstack([0.5 * h**2 * I2, h * I2])
        # white-acceleration noise, discretized exactly (van Loan)
        W[t] = 1e-2 * np.block([[h**3 / 3 * I2, h**2 / 2 * I2], [h**2 / 2 * I2, h * I2]])
    C = np.broadcast_to(np.hstack([I2, 0 * I2]), (T, 2, 4))
    V = np.broadcast_to(np.diag([2e-4, 3e-4]), (T, 2, 2))
    system = LinearGaussianSystem(A=A, B=B, C=C, W=W, V=V, position=np.hstack([I2, 0 * I2]))
    # a plan that satisfies the planned dynamics with some controls
    u = rng.normal(size=(T, 2))
    x = np.zeros((T + 1, 4))
    for t in range(T):
        x[t + 1] = A[t] @ x[t] + B[t] @ u[t]
    return system, Plan(states=x, controls=u)


def kron_chain(T, dt=0.1, rho=0.9, q=1e-2, mean=None):
    """Position-velocity chain in the plane, Abar = [[1, dt], [0, rho]] (x) I2,
    Wbar = Q (x) I2, Sigma_0 = 0: every position covariance is isotropic, c_t I2."""
    from trajrisk.distribution import TrajectoryDistribution

    A2 = np.array([[1.0, dt], [0.0, rho]])
    Q2 = q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    A = np.broadcast_to(np.kron(A2, np.eye(2)), (T, 4, 4))
    W = np.broadcast_to(np.kron(Q2, np.eye(2)), (T, 4, 4))
    if mean is None:
        s = np.linspace(0, 1, T + 1)
        mean = np.stack([s, 0.2 * np.sin(3 * s)], axis=1)
    Pm = np.hstack([np.eye(2), np.zeros((2, 2))])
    return TrajectoryDistribution.from_chain(mean, A, W, Pm)


@pytest.fixture
def ground_plan() -> Plan:
    return Plan.from_waypoints([[0.1, 0.1], [0.5, 0.8], [0.9, 0.9]], step=0.05)


@pytest.fixture
def ground_system(ground_plan) -> LinearGaussianSystem:
    return ground_robot(ground_plan, Z=1e-3, V=1e-3)


@pytest.fixture(scope="session")
def demo_safe_plans(tmp_path_factory, request):
    """The quick safety-levels plans of the demo environment (25, 50, 75 and
    99 %), planned once per session in fresh processes (reproducible):
    shared by the safety tests and the quick experiments, and by the test
    workers (one plans them, the others read its pickle)."""
    from trajrisk.experiments import safety_levels

    def plan():
        return safety_levels.safe_plans(safety_levels.Config.quick(0))

    if not hasattr(request.config, "workerinput"):  # not a pytest-xdist worker
        return plan()
    return _shared(tmp_path_factory.getbasetemp().parent / "demo_safe_plans", plan)


def _shared(base, compute, wait=600.0):
    """compute() once for all test workers: the first to create ``base``.lock
    computes and writes ``base``.pkl; the others wait for it (and compute
    themselves if it does not come)."""
    import os
    import pickle
    import time

    done, lock = base.with_suffix(".pkl"), base.with_suffix(".lock")
    try:
        os.mkdir(lock)  # atomic: one worker wins
    except FileExistsError:
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline:
            if done.exists():
                return pickle.loads(done.read_bytes())
            time.sleep(0.2)
        return compute()
    value = compute()
    tmp = base.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_bytes(pickle.dumps(value))
    os.replace(tmp, done)
    return value
