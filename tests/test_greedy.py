"""The selection games and the final evaluation: one batched greedy game of all learners × all starts, compiled on
padded lanes like the engine's ticks; the same scores as the eager games to float rounding, and learner ``k``'s
bits those of the single run of its seed whatever the batch."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from conftest import compose
from torch.utils._pytree import tree_flatten

from fuzzytorch.games import PursuitEvasion, capture_times, classical_policies
from fuzzytorch.training import Trainer, compile_cache, to_config
from fuzzytorch.training import greedy as greedy_module
from fuzzytorch.training.greedy import GreedyGames, GreedyPolicy

# The paper's classical times of case 1 (Table II): what the shared greedy tick must still play.
TABLE_II = [9.6, 10.4, 4.5, 8.5]
CASE_1 = [(-6, 7), (-7, -7), (2, 4), (3, -8)]


# An actor that steers towards the line of sight (the consequent of a rule: half its δ centre), so that the
# perturbed pursuers capture (each at its own tick).
STEER_TO_DELTA = torch.tensor([-0.5, -0.5, -0.5, 0.0, 0.0, 0.0, 0.5, 0.5, 0.5]).view(9, 1)


def perturbed_trainer(overrides: list[str], learners: int, seed: int) -> Trainer:
    """A trainer (nothing trained) whose learner ``k``'s controllers are moved by noise drawn from seed ``seed + k``
    alone, so that every learner plays its own games and learner ``k`` of a batch has the controller of the
    single trainer of seed ``seed + k``."""
    trainer = Trainer(to_config(compose([f"learners={learners}", f"seed={seed}", "train.progress=false",
                                         "train.compile=true", *overrides])))
    for role in trainer.learning:
        agent = trainer.agents[role]
        state = agent.state()
        for name in agent.controller():
            value = state[name]
            if value.is_floating_point():
                noise = [torch.randn(value.shape[1:], generator=torch.Generator().manual_seed(1000 * (seed + k)
                                                                                               + len(name)),
                                     dtype=value.dtype) for k in range(learners)]
                value.add_(0.2 * torch.stack(noise))
        if "actor.consequents" in state and state["actor.consequents"].shape[1:] == (9, 1):  # the two cars' (δ, δ̇)
            state["actor.consequents"].add_(STEER_TO_DELTA.to(state["actor.consequents"].dtype))
    return trainer


def selection_play(trainer: Trainer, games: GreedyGames | None = None):
    """Every learning role's selection games against the strategies (every tensor ``(L, S, …)``)."""
    scoring, out = trainer.scoring, {}
    games = games or trainer.greedy
    for role in trainer.learning:
        players = {**getattr(scoring, "classical", {}), **getattr(scoring, "strategies", {}),
                   role: GreedyPolicy.of(trainer.agents[role])}
        if hasattr(scoring, "positions"):
            starts = scoring.rules.initial_state(torch.tensor(scoring.positions, dtype=trainer.dtype))
            out[role] = games.play(scoring.game, starts, players, scoring.rules.max_steps)
        else:
            starts = scoring.game.reset(scoring.keys, torch.zeros_like(scoring.keys))
            out[role] = games.play(scoring.game, starts, players, scoring.max_steps)
    return out


def leaves(played) -> list[torch.Tensor]:
    return tree_flatten(played)[0]


def test_the_shared_greedy_tick_plays_table_ii():
    game = PursuitEvasion()
    assert capture_times(game, *classical_policies(game), CASE_1) == TABLE_II
    assert capture_times(game, *classical_policies(game), CASE_1, learners=2) == [TABLE_II, TABLE_II]


@pytest.fixture(scope="module")
def case_1_batch():
    return perturbed_trainer(["game=case1"], learners=3, seed=4)


def test_compiled_selection_games_equal_the_eager_ones_to_float_rounding(case_1_batch):
    trainer = case_1_batch
    assert trainer.greedy.compiled
    compiled = selection_play(trainer)["pursuer"]
    eager = selection_play(trainer, GreedyGames(trainer.L))["pursuer"]
    assert compiled.returns["pursuer"].shape == (3, 16)
    assert torch.equal(compiled.length, eager.length) and torch.equal(compiled.terminated, eager.terminated)
    assert int(compiled.terminated.sum()) > 0  # captures: their ticks are compared too
    for a, b in zip(leaves(compiled), leaves(eager), strict=True):
        if a.is_floating_point():
            torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-9)
    # the scores the trainer keeps its best controller by: capture times through the compiled games
    policy = GreedyPolicy.of(trainer.agents["pursuer"])
    times = np.array(trainer.scoring.evaluate({"pursuer": policy}, trainer.scoring.positions), dtype=float)
    steps = np.where(eager.terminated.numpy(), eager.length.numpy() * 0.1, np.nan)
    np.testing.assert_allclose(times, steps, rtol=0, atol=1e-9)


def test_learner_k_of_a_compiled_batch_plays_the_single_runs_selection_games_bit_for_bit(case_1_batch):
    batch = selection_play(case_1_batch)["pursuer"]
    for k in (0, 2):  # (one compile: 1 and 3 learners share the 16 lanes; 17 learners: the slow test below)
        single = selection_play(perturbed_trainer(["game=case1"], learners=1, seed=4 + k))["pursuer"]
        for a, b in zip(leaves(batch), leaves(single), strict=True):
            assert torch.equal(a[k], b[0])


def test_selection_games_loaded_from_the_compile_cache_score_what_the_fresh_build_scored(case_1_batch, monkeypatch):
    """What a new process does: the greedy games' package read back from the cache directory (no export, no
    compile) plays every game of the batch as the package this process built (or loaded) first, bit for bit;
    tests/test_compile_cache.py does it across processes of ``python train.py``."""
    aot = compile_cache.os.environ.get(compile_cache.AOT_ENV, "").strip().lower()
    if compile_cache.cache_directory() is None or aot in compile_cache.OFF:
        pytest.skip("the compile cache or the ahead-of-time compile is off")
    first = selection_play(case_1_batch)["pursuer"]
    assert getattr(next(iter(case_1_batch.greedy._functions.values())), "loader", None) is not None  # a package
    monkeypatch.setattr(greedy_module, "_SHARED", {})  # as in a new process
    monkeypatch.setattr(case_1_batch.greedy, "_functions", {})
    built, loaded = compile_cache.COUNTS["built"], compile_cache.COUNTS["loaded"]
    again = selection_play(case_1_batch)["pursuer"]
    assert (compile_cache.COUNTS["built"], compile_cache.COUNTS["loaded"]) == (built, loaded + 1)
    assert int(first.terminated.sum()) > 0
    for a, b in zip(leaves(first), leaves(again), strict=True):
        assert torch.equal(a, b)


def test_greedy_games_whose_compiles_fail_play_eagerly_with_a_warning(case_1_batch, monkeypatch, caplog):
    """The engine's fallbacks: the ahead-of-time compile fails (a warning), then torch.compile (a warning), and the
    games are played eagerly from then on, their scores the eager games'."""
    import logging

    def broken(*args, **kwargs):
        raise RuntimeError("no C++ compiler here")

    trainer = case_1_batch
    games = GreedyGames(trainer.L, True, lambda lanes: trainer._tick_for(lanes).agents)
    monkeypatch.setattr(compile_cache, "compiled_chunk", broken)
    monkeypatch.setattr(greedy_module.torch, "compile", lambda *a, **k: broken)
    with caplog.at_level(logging.WARNING, logger="fuzzytorch"):
        played = selection_play(trainer, games)["pursuer"]
    assert "greedy games: the ahead-of-time compile failed (RuntimeError: no C++ compiler here)" in caplog.text
    assert "greedy games: torch.compile failed (RuntimeError: no C++ compiler here)" in caplog.text
    assert not games.compiled and games.compiles == 0
    eager = selection_play(trainer, GreedyGames(trainer.L))["pursuer"]
    for a, b in zip(leaves(played), leaves(eager), strict=True):
        assert torch.equal(a, b)


@pytest.mark.slow
@pytest.mark.parametrize("game", ["case1", "case3", "case3_distance", "pendulum", "multi_pursuer"])
def test_learner_k_of_17_is_its_single_run_and_the_eager_games_to_rounding(game):
    """17 learners (32 lanes) against the single runs (16 lanes): every game the protocol scores, the two-car
    cases by capture time (case 3: both roles learn; with the distance input too), the others by their greedy
    return."""
    overrides = [f"game={game}"] + (["game.pursuers=2"] if game == "multi_pursuer" else [])
    batch = perturbed_trainer(overrides, learners=17, seed=0)
    compiled = selection_play(batch)
    eager = selection_play(batch, GreedyGames(17))
    for k in (0, 16):
        single = selection_play(perturbed_trainer(overrides, learners=1, seed=k))
        for role in batch.learning:
            for a, b in zip(leaves(compiled[role]), leaves(single[role]), strict=True):
                assert torch.equal(a[k], b[0]), (role, k)
    for role in batch.learning:
        for a, b in zip(leaves(compiled[role]), leaves(eager[role]), strict=True):
            if a.is_floating_point():
                torch.testing.assert_close(a, b, rtol=1e-6, atol=1e-6)
            else:
                assert (a != b).float().mean() < 0.02, role  # (an end one tick apart after rounding, at most)


def test_a_run_in_which_nothing_learns_plays_its_classical_games_eagerly():
    trainer = Trainer(to_config(compose(["method=classical", "train.compile=true"])))
    times = trainer.evaluate({}, [list(p) for p in CASE_1])
    assert times == [TABLE_II] and trainer.greedy.compile_seconds == 0.0
    assert not math.isnan(trainer.compile_time)
