"""Shared helpers: compose the project's Hydra config in-process, run train.py in a subprocess."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# The suite's compiled chunks go to a cache of its own, not the user's (~/.cache/fuzzytorch/compiled), whose
# packages the tests' configurations would otherwise push out; kept between runs of the suite (a private directory
# of this user under the system's temporary directory, checked like any cache: fuzzytorch/training/compile_cache.py)
# unless FUZZYTORCH_COMPILE_CACHE is set.  Subprocesses (train.py) inherit it.
os.environ.setdefault("FUZZYTORCH_COMPILE_CACHE", os.path.join(
    tempfile.gettempdir(), f"fuzzytorch-test-compile-cache-{os.getuid() if hasattr(os, 'getuid') else 'user'}"))


def eager_unless_asked(overrides: list[str], keep: tuple[str, ...] = ("train.compile=",)) -> list[str]:
    """``overrides`` with ``train.compile=false`` unless one of them starts with one of ``keep``: the test runs are
    a few episodes each, and a compile costs 10-30 s (more on a loaded machine), so the tests run eagerly unless
    they ask for the compiled engine (tests/test_engine.py and the equivalence tests)."""
    if any(o.lstrip("+~").startswith(keep) for o in overrides):
        return list(overrides)
    return [*overrides, "train.compile=false"]


def compose(overrides: list[str] | None = None):
    """The config ``python train.py <overrides>`` would run, composed by Hydra's compose API (eagerly unless the
    overrides name ``train.compile``: :func:`eager_unless_asked`)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    from fuzzytorch.training import register_configs

    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return hydra_compose("config", overrides=eager_unless_asked(overrides or []))


def run_train_py(args: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    """``python train.py <args>`` (eagerly unless the args name ``train.compile``, or resume a run, which keeps its
    own engine: :func:`eager_unless_asked`)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    args = eager_unless_asked(args, keep=("train.compile=", "resume="))
    return subprocess.run([sys.executable, str(ROOT / "train.py"), *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)


def read_results(out: Path) -> dict:
    return json.loads((out / "results.json").read_text())


@pytest.fixture
def one_thread():
    """Tiny tensors: a second thread only adds synchronisation (and, on a busy machine, a lot of it).  A test
    module takes it with ``pytestmark = pytest.mark.usefixtures("one_thread")``."""
    import torch  # not at the top: the cache variable above is set before torch is first imported

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture
def small_overrides() -> list[str]:
    """A fast game (at most 150 steps) so that short runs stay short."""
    return ["game.max_steps=150", "train.progress=false"]


# The agent protocol is pure (state in, state out); these drive an agent imperatively, as the eager engine does.
def agent_learn(agent, transition):
    """One ``learn`` from the agent's own state, written back; returns the TD error."""
    state, td_error = agent.learn(agent.state(), transition)
    agent.load_state(state)
    return td_error


def agent_begin(agent, mask, episode) -> None:
    agent.load_state(agent.begin_episode(agent.state(), mask, episode))


def agent_act(agent, obs, steps):
    return agent.act(agent.state(), obs, steps)
