from __future__ import annotations

import os

import pytest
import torch

torch.set_num_threads(int(os.environ.get("TORCHRL_IRL_TEST_THREADS", "1")))


@pytest.fixture(autouse=True)
def _restore_threads():
    """Give every test the suite's thread count back: a recipe's ``main`` calls ``torch.set_num_threads``, and a
    run with more threads than free cores leaves every later test thrashing on the shared machine."""
    n = torch.get_num_threads()
    yield
    if torch.get_num_threads() != n:
        torch.set_num_threads(n)


@pytest.fixture()
def one_thread():
    """Exactly one torch thread for the test (the tabular passes are many small ops: extra threads only add
    scheduling latency on shared cores), whatever TORCHRL_IRL_TEST_THREADS says."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="session")
def pendulum_random_demos():
    """Three random-policy Pendulum episodes in the demo format (fast to make, valid structure)."""
    from torchrl_irl.data import collect_demos
    from torchrl_irl.envs import make_env

    torch.manual_seed(0)
    return collect_demos(None, make_env("Pendulum-v1", seed=0), 3, seed=0, progress=False)


@pytest.fixture()
def demos(pendulum_random_demos):
    return pendulum_random_demos.clone()


@pytest.fixture(autouse=True)
def _release_run_dirs():
    """Recipes run in-process: release the run-directory locks a failed ``main()`` left held."""
    yield
    import sys

    common = sys.modules.get("torchrl_irl.trainers.common")
    if common is not None:
        common.release_runs()


@pytest.fixture(scope="session", autouse=True)
def _no_user_experts(tmp_path_factory):
    """The user's experts (``$TORCHRL_IRL_ASSETS``, else ``~/.local/share/torchrl_irl/experts``) are read before the
    shipped ones: point them at an empty folder so that an expert a developer trained never changes a result here
    (subprocesses inherit it)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("TORCHRL_IRL_ASSETS", str(tmp_path_factory.mktemp("user_experts")))
        yield
