"""The engine runs every agent's own code, eagerly or compiled, with the same results; it knows no agent."""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass

import numpy as np
import pytest
import torch
from torch.func import functional_call
from torch.utils._pytree import tree_flatten

from fuzzytorch import rng
from fuzzytorch.agents import (
    Agent,
    DaiConfig,
    QLearningConfig,
    QLFISConfig,
    output_and_gradients,
    prefixed,
    register_method,
    sub,
)
from fuzzytorch.nn import TSK
from fuzzytorch.optim import Traces, td_lambda
from fuzzytorch.training import Trainer, compile_cache
from fuzzytorch.training import engine as engine_module
from fuzzytorch.training.config import Config, EvalConfig, GameConfig, TrainConfig
from fuzzytorch.training.engine import Engine, Packer, padded_lanes

# 75 steps a game with 16 ticks a chunk: every time-limit end falls inside a chunk.  Near starts and a wide
# capture radius make untrained pursuers capture too.
MAX_STEPS, TICKS, CAPTURE_RADIUS, START_EXTENT = 75, 16, 0.5, 2.0

pytestmark = pytest.mark.usefixtures("one_thread")


# ---------------------------------------------------------------------------------------------- a user's agent
@dataclass
class FirstOrderCriticConfig:
    """A method a user adds without touching the engine: its schema and its agent."""

    name: str = "first_order_critic"
    gamma: float = 0.95
    lam: float = 0.9
    critic_lr: float = 0.05
    actor_lr: float = 0.01
    sigma: float = 0.08


class FirstOrderCriticAgent(Agent):
    """Zero-order TSK actor u(δ, δ̇), first-order TSK critic V(δ, δ̇) trained by TD(λ) with autograd gradients."""

    learns = True

    def __init__(self, cfg, learners, keys, max_steer, episodes, dtype=torch.float64, device="cpu", stream=1):
        super().__init__(learners)
        self.cfg, self.stream = cfg, stream
        ranges = [(-1.0, 1.0), (-2.0, 2.0)]
        self.actor = TSK(2, 1, 3, learners=learners, ranges=ranges, dtype=dtype)
        self.critic = TSK(2, 1, 3, order=1, learners=learners, ranges=ranges, dtype=dtype)
        self.critic_trace = Traces(self.critic.named_parameters())
        self.register_buffer("keys", keys.clone())

    def begin_episode(self, state, mask, episode):
        zeroed = {k: torch.where(mask.view(-1, *[1] * (v.dim() - 1)), 0.0, v) for k, v in state.items()
                  if k.startswith("critic_trace.")}
        return {**state, **zeroed}

    def greedy(self, state, obs):
        return functional_call(self.actor, sub(state, "actor"), (obs[..., :2],)).squeeze(-1)

    def act(self, state, obs, steps):
        u = self.greedy(state, obs)
        return u + self.cfg.sigma * rng.normal(state["keys"], self.stream, steps, u.dtype)

    def learn(self, state, t):
        cfg, critic = self.cfg, sub(state, "critic")
        v_next = functional_call(self.critic, critic, (t.next_obs[..., :2],)).squeeze(-1)
        target = t.reward + cfg.gamma * torch.where(t.terminated, 0.0, v_next)
        v, dv = output_and_gradients(self.critic, critic, t.obs[..., :2])  # by torch.func
        td = target - v.squeeze(-1)
        ok = t.active & torch.isfinite(td)
        critic, traces = td_lambda(critic, dv, td, cfg.critic_lr, cfg.gamma * cfg.lam,
                                   traces=sub(state, "critic_trace"), active=ok)
        u, du = self.actor.output_and_gradients(t.obs[..., :2], sub(state, "actor"))  # the layer's closed form
        actor, _ = td_lambda(sub(state, "actor"), du, td * (t.action - u) / cfg.sigma, cfg.actor_lr, 0.0, active=ok)
        return {**state, **prefixed(critic, "critic"), **prefixed(traces, "critic_trace"),
                **prefixed(actor, "actor")}, td


register_method("first_order_critic", FirstOrderCriticConfig, FirstOrderCriticAgent)


# ---------------------------------------------------------------------------------------------- helpers
def make_trainer(learners: int, case: int = 1, compile: bool = False, method=None, episodes: int = 4,
                 chunk: int = TICKS) -> Trainer:
    """Paper schedules (1000 episodes), paused after ``episodes``: a few hundred ticks per learner."""
    game = GameConfig(name=f"case{case}", case=case, learners="both" if case == 3 else "pursuer",
                      max_steps=MAX_STEPS, capture_radius=CAPTURE_RADIUS)
    train = TrainConfig(episodes=1000, stop_after=episodes, progress=False, chunk=chunk, compile=compile,
                        start_extent=START_EXTENT)
    kwargs = {"method": method} if method is not None else {}
    return Trainer(Config(game=game, train=train, eval=EvalConfig(every=2), learners=learners, **kwargs))


def compiles() -> int:
    """Chunks compiled so far in this process: packages built or loaded (AOTInductor), graphs dynamo traced."""
    from torch._dynamo.utils import counters

    counts = compile_cache.COUNTS
    return counts["built"] + counts["loaded"] + counters["stats"]["unique_graphs"] - counts["export graphs"]


def trained_pair(learners: int, case: int = 1, method=None, episodes: int = 4) -> tuple[Trainer, Trainer]:
    eager = make_trainer(learners, case, False, method, episodes)
    compiled = make_trainer(learners, case, True, method, episodes)
    eager.train()
    graphs = compiles()
    compiled.train()
    assert not eager.engine.compiled and compiled.engine.compiled and compiled.engine.compile_seconds > 0
    # the chunk compiled once (restarts and episode ends never recompile), and each pairing of the selection games once
    selection = compiled.greedy.compiles
    assert selection == len(compiled.learning) and compiles() - graphs == 1 + selection
    return eager, compiled


def assert_same_training(a: Trainer, b: Trainer, atol: float) -> None:
    assert b.total_steps() == a.total_steps() > 0
    assert torch.equal(b.steps, a.steps) and torch.equal(b.episode, a.episode)
    np.testing.assert_array_equal(b.lengths, a.lengths)
    np.testing.assert_array_equal(b.capture_step, a.capture_step)
    np.testing.assert_allclose(b.returns, a.returns, rtol=0, atol=atol)
    np.testing.assert_allclose(b.td_abs, a.td_abs, rtol=0, atol=atol)
    for role in a.learning:
        state_a, state_b = a.agents[role].state(), b.agents[role].state()
        assert set(state_a) == set(state_b)
        for name, value in state_a.items():  # parameters, traces, schedules, keys
            torch.testing.assert_close(state_b[name], value, rtol=0, atol=atol, msg=name)
        for name, value in a.best_actor[role].items():  # the greedy selection saw the same controllers
            torch.testing.assert_close(b.best_actor[role][name], value, rtol=0, atol=atol)
        np.testing.assert_array_equal(b.best_score[role], a.best_score[role])


# ---------------------------------------------------------------------------------------------- one engine
def test_eager_ticks_match_a_hand_driven_tick_loop():
    """Trainer.tick (one eager tick, episode ends handled) and the engine's eager chunks play the same ticks."""
    by_chunks = make_trainer(2, episodes=2)
    by_chunks.train()
    by_ticks = make_trainer(2, episodes=2)
    while bool(by_ticks.running.any()):
        by_ticks.tick()
    assert (by_chunks.lengths[:, :2] % TICKS != 0).any()  # episodes did end inside chunks
    assert_same_training(by_ticks, by_chunks, atol=0)


@pytest.mark.parametrize(("label", "case", "method", "learners"), [
    pytest.param("qlfis", 1, None, 3, marks=pytest.mark.slow),  # qlfis compiled: the compiled_batch tests
    pytest.param("qlfis, both roles learn (case 3)", 3, None, 2, marks=pytest.mark.slow),
    pytest.param("dai (torch.func gradients of a network)", 1, DaiConfig(), 2, marks=pytest.mark.slow),
    pytest.param("tabular Q(lambda)", 1, QLearningConfig(), 3, marks=pytest.mark.slow),
    ("a user's agent, no engine code", 1, FirstOrderCriticConfig(), 2),
])
def test_compiled_engine_matches_the_eager_one(label, case, method, learners):
    # Learning amplifies rounding differences (two learning players and a first-order critic fastest: ~1e-7
    # after four episodes), so those play two episodes.
    short = case == 3 or isinstance(method, FirstOrderCriticConfig)
    eager, compiled = trained_pair(learners, case, method, episodes=2 if short else 4)
    assert eager.learning == compiled.learning and (case != 3 or len(compiled.learning) == 2)
    assert_same_training(eager, compiled, atol=1e-8)


@pytest.mark.slow
@pytest.mark.parametrize("option", ["critic_inputs=state", "tune_inputs=False", "bootstrap_on_truncation=False",
                                    "exploration_decay=inverse_episode", "n_mfs=5"])
def test_every_qlfis_option_compiles_and_matches_eager(option):
    key, value = option.split("=")
    value = {"False": False}.get(value, int(value) if value.isdigit() else value)
    # 125 critic rules amplify rounding fastest (measured after four episodes: 1.1e-8 on a trace of size 4, i.e.
    # 3e-9 relative), so that option plays two episodes.
    eager, compiled = trained_pair(2, method=QLFISConfig(**{key: value}), episodes=2 if key == "n_mfs" else 4)
    assert_same_training(eager, compiled, atol=1e-8)


def test_a_diverging_learner_is_caught_in_either_way():
    """A non-finite TD error is reported, never applied; the learner is frozen and the others go on."""
    eager, compiled = make_trainer(3, episodes=2), make_trainer(3, episodes=2, compile=True)
    for trainer in (eager, compiled):
        with torch.no_grad():
            trainer.agents["pursuer"].critic.consequents[1, 4] = float("inf")
        trainer.train()
    assert compiled.frozen.tolist() == eager.frozen.tolist() == [False, True, False]
    assert [d.as_dict() for d in compiled.divergences] == [d.as_dict() for d in eager.divergences]
    assert_same_training(eager, compiled, atol=1e-8)


def test_a_compiled_run_resumes_eagerly_exactly():
    """The compiled chunks write the agents' own tensors: their state continues in the other way."""
    reference = make_trainer(3, episodes=6)
    reference.train()
    first = make_trainer(3, episodes=3, compile=True)
    first.train()
    second = make_trainer(3, episodes=6)
    second.load_state_dict(first.state_dict())
    second.train()
    assert_same_training(reference, second, atol=1e-8)


def test_a_compiled_batch_is_its_single_learners_bit_for_bit():
    """Learner k of a compiled batch plays the single compiled run with seed + k, bit for bit: the compiled code
    runs on 16 learner lanes either way (the learners padded), so every lane goes through the same vector code."""
    batch = make_trainer(3, compile=True, episodes=2)
    batch.train()
    single = Trainer(Config(game=batch.cfg.game, train=batch.cfg.train, eval=batch.cfg.eval, learners=1, seed=2))
    graphs = compiles()
    single.train()
    assert batch.engine.lanes == single.engine.lanes == 16
    assert compiles() - graphs == 0  # the batch's compiled chunk and selection games
    assert single.greedy.compiles == 0 and len(single.greedy._functions) == 1
    assert_same_learner(batch, 2, single, 0)


def assert_same_learner(batch: Trainer, k: int, single: Trainer, j: int = 0) -> None:
    """Learner ``k`` of ``batch`` and learner ``j`` of ``single`` played the same, bit for bit."""
    episodes = min(batch.E, single.E)  # (a grown run's records are longer)
    for name in ("lengths", "capture_step", "returns", "td_abs"):
        np.testing.assert_array_equal(getattr(batch, name)[k, :episodes], getattr(single, name)[j, :episodes],
                                      err_msg=name)
    assert int(batch.steps[k]) == int(single.steps[j]) > 0
    for role in batch.learning:
        assert batch.best_score[role][k] == single.best_score[role][j]
        for name, value in single.agents[role].state().items():
            assert torch.equal(batch.agents[role].state()[name][k], value[j]), (role, name)
        for name, value in single.best_actor[role].items():
            assert torch.equal(batch.best_actor[role][name][k], value[j]), (role, name)


def assert_same_run(a: Trainer, b: Trainer) -> None:
    """Two trainers of the same learners played the same, bit for bit."""
    assert a.L == b.L
    for k in range(a.L):
        assert_same_learner(a, k, b, k)
    assert a.eval_history[-1]["episode"] == b.eval_history[-1]["episode"]


@pytest.fixture(scope="module")
def compiled_batch() -> Trainer:
    """Four learners, compiled, three episodes (the compiled chunk of this module's other QLFIS trainers)."""
    trainer = make_trainer(4, compile=True, episodes=3)
    trainer.train()
    return trainer


def test_the_last_learner_of_a_compiled_batch_of_four_is_the_compiled_run_of_its_seed(compiled_batch):
    k = 3
    single = Trainer(dataclasses.replace(compiled_batch.cfg, learners=1, seed=k))
    graphs = compiles()
    single.train()
    assert single.engine.compiled and compiles() == graphs  # the batch's compiled chunk
    assert_same_learner(compiled_batch, k, single)


def test_a_chunk_loaded_from_the_compile_cache_plays_the_compiled_run_bit_for_bit(compiled_batch, monkeypatch):
    """What a new process does: the package of this shape read back from the cache directory (nothing compiled)
    plays what the chunk this process compiled played (tests/test_compile_cache.py does it across processes)."""
    if compile_cache.cache_directory() is None:
        pytest.skip(f"the compile cache is off ({compile_cache.ENV})")
    monkeypatch.setattr(engine_module, "_SHARED", {})  # as in a new process
    built, loaded = compile_cache.COUNTS["built"], compile_cache.COUNTS["loaded"]
    again = make_trainer(4, compile=True, episodes=3)
    again.train()
    assert (compile_cache.COUNTS["built"], compile_cache.COUNTS["loaded"]) == (built, loaded + 1)
    assert again.engine.compile_seconds < 5  # a load: no export, no C++ compiler (well under a second when quiet)
    assert_same_run(compiled_batch, again)


def test_a_paused_compiled_run_resumes_to_the_straight_one_bit_for_bit(compiled_batch):
    first = make_trainer(4, compile=True, episodes=1)
    first.train()
    assert first.status() == "paused"
    second = make_trainer(4, compile=True, episodes=3)
    second.load_state_dict(first.state_dict())
    second.train()
    assert_same_run(compiled_batch, second)


def test_a_grown_compiled_run_is_the_straight_one_bit_for_bit(compiled_batch):
    """A budget of 2 episodes grown to 3 on resume (the schedule's length kept) against 3 straight."""
    def trainer(episodes: int) -> Trainer:
        train = dataclasses.replace(compiled_batch.cfg.train, episodes=episodes, stop_after=None,
                                    schedule_episodes=1000)
        return Trainer(dataclasses.replace(compiled_batch.cfg, train=train))

    first = trainer(2)
    first.train()
    grown = trainer(3)
    grown.load_state_dict(first.state_dict())
    grown.train()
    assert first.status() == grown.status() == "finished"
    assert_same_run(compiled_batch, grown)


@pytest.mark.slow
def test_every_lane_of_a_larger_batch_is_its_single_run():
    """17 learners run on 32 lanes (two blocks of 16), one learner on 16: learners 0, 5, 15 and 16 of the batch are
    their single runs, bit for bit (two compiles of their own)."""
    batch = make_trainer(17, compile=True, episodes=2)
    batch.train()
    assert batch.engine.lanes == 32
    for k in (0, 5, 15, 16):
        single = Trainer(dataclasses.replace(batch.cfg, learners=1, seed=k))
        single.train()
        assert_same_learner(batch, k, single)


# ---------------------------------------------------------------------------------------------- the compile
def test_the_engine_is_compiled_whatever_the_budget_and_says_so(caplog):
    """No decision by the budget (a paused or grown run would switch engines, and so numbers, between its parts):
    compiled unless train.compile=false.  Building a trainer compiles nothing yet."""
    with caplog.at_level(logging.INFO, logger="fuzzytorch"):
        short = Trainer(Config(train=TrainConfig(episodes=1000, stop_after=1)))
        long = Trainer(Config(train=TrainConfig(episodes=1000), learners=40))
        eager = Trainer(Config(train=TrainConfig(episodes=1, compile=False)))
    assert short.engine.compiled and long.engine.compiled and not eager.engine.compiled
    assert (short.engine.lanes, long.engine.lanes) == (16, 48)
    assert (short.engine_name, long.engine_name, eager.engine_name) == ("compiled", "compiled", "eager")
    assert "engine: compiled, 40 learners on 48 lanes" in caplog.text and "engine: eager (train.compile=false)" in \
        caplog.text


def test_a_failed_compile_falls_back_to_eager_with_a_warning(caplog, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("no C++ compiler here")

    eager = make_trainer(2, episodes=2)
    eager.train()
    fallback = make_trainer(2, episodes=2, compile=True)
    monkeypatch.setattr(engine_module, "_SHARED", {})  # (this process compiled the chunk of this shape already)
    monkeypatch.setattr(compile_cache, "compiled_chunk", broken)
    monkeypatch.setattr(engine_module.torch, "compile", lambda *a, **k: broken)
    with caplog.at_level(logging.WARNING, logger="fuzzytorch"):
        fallback.train()
    assert "the ahead-of-time compile failed (RuntimeError: no C++ compiler here)" in caplog.text
    assert "torch.compile failed" in caplog.text and "no C++ compiler here" in caplog.text
    assert not fallback.engine.compiled
    assert_same_training(eager, fallback, atol=0)


def test_a_package_that_fails_when_called_is_forgotten_and_compiled_just_in_time(tmp_path, caplog, monkeypatch):
    """A package that loads but whose call raises: its record is removed (no later process loads it), the leaves
    the loop writes in place are restored, and the chunk (and the greedy games) compile just in time instead;
    ``torch.compile`` stands in as the function itself, run by ``torch.while_loop`` eagerly."""
    record = tmp_path / "key.json"
    record.write_text("{}")

    def failing(*args):
        for leaf in args[1:]:  # a failure after the loop wrote into the leaves it updates in place
            if leaf.is_floating_point() and leaf[0].numel() >= engine_module.APART:
                leaf.add_(1.0)
        raise RuntimeError("bad package")

    failing.loader, failing.record = object(), record
    eager = make_trainer(2, episodes=2)
    eager.train()
    trainer = make_trainer(2, episodes=2, compile=True)
    from fuzzytorch.training import greedy as greedy_module

    monkeypatch.setattr(engine_module, "_SHARED", {})  # as in a new process: nothing compiled yet
    monkeypatch.setattr(greedy_module, "_SHARED", {})
    monkeypatch.setattr(compile_cache, "compiled_chunk", lambda *a, **k: failing)
    monkeypatch.setattr(engine_module.torch, "compile", lambda function, **kwargs: function)
    with caplog.at_level(logging.WARNING, logger="fuzzytorch"):
        trainer.train()
    assert "engine: the compiled package failed when called (RuntimeError: bad package)" in caplog.text
    assert "greedy games: the compiled package failed when called" in caplog.text
    assert not record.exists() and trainer.engine.compiled and trainer.engine._package_failed
    assert_same_training(eager, trainer, atol=1e-9)


def test_every_engine_compiles_its_own_code_object():
    """Dynamo gives up after 8 compiled variants of one code object: engines must not share theirs."""
    a = engine_module._own_code(make_trainer(1).engine._chunk)
    b = engine_module._own_code(make_trainer(1).engine._chunk)
    assert a.__code__ is not b.__code__ and a.__code__ != b.__code__
    assert a.__name__.startswith("engine_chunk_")


def test_the_compile_cache_keys_on_the_loop_body():
    """while_loop graphs are cached (across processes) and a change inside the body is a different entry."""
    import secrets

    from torch._dynamo.utils import counters

    def make(scale: float):
        def f(x):
            return torch.while_loop(lambda k, y: k < 3, lambda k, y: (k + 1, y * scale + 1.0),
                                    (torch.zeros((), dtype=torch.int64), x))[1]
        return f

    x = torch.ones(4, dtype=torch.float64)
    first, other = 0.5 + secrets.randbelow(10**9) * 1e-12, 0.25 + secrets.randbelow(10**9) * 1e-12  # never cached
    hits, outputs = [], []
    for scale in (first, first, other):
        torch._dynamo.reset()
        before = dict(counters["inductor"])
        with engine_module._cacheable_while_loop():
            outputs.append(torch.compile(make(scale), fullgraph=True)(x))
        delta = {k: counters["inductor"][k] - before.get(k, 0) for k in ("fxgraph_cache_hit", "fxgraph_cache_bypass")}
        assert delta["fxgraph_cache_bypass"] == 0  # while_loop graphs are cacheable
        hits.append(delta["fxgraph_cache_hit"])
    assert hits == [0, 1, 0]  # stored, found again, and a changed body is not taken for it
    for scale, out in zip((first, first, other), outputs, strict=True):
        expected = ((1.0 * scale + 1.0) * scale + 1.0) * scale + 1.0
        torch.testing.assert_close(out, torch.full((4,), expected, dtype=torch.float64))


def test_learners_are_padded_to_whole_blocks_of_16_lanes():
    assert [padded_lanes(n) for n in (1, 2, 15, 16, 17, 32, 33, 1000, 1024)] == [16, 16, 16, 16, 32, 32, 48, 1008,
                                                                                   1024]


def test_the_packer_round_trips_any_state_learners_last():
    L = 3
    tree = {"a": torch.randn(L, 2, 5, dtype=torch.float64), "b": torch.arange(L),
            "c": torch.tensor([True, False, True]), "d": (torch.randn(L, dtype=torch.float32),)}
    packer = Packer(tree, L)
    packed = packer.pack(tree)
    assert [t.shape for t in packed] == [(10, L), (2, L), (1, L)]  # float64, int64 (ints and bools), float32
    back = packer.unpack(packed)
    for key in ("a", "b", "c"):
        assert back[key].dtype == tree[key].dtype and torch.equal(back[key], tree[key])
    assert torch.equal(back["d"][0], tree["d"][0])
    with pytest.raises(ValueError, match="learner dim first"):
        Packer({"x": torch.zeros(2, 3)}, L)


def test_an_engine_runs_any_tick_of_the_protocol():
    """The engine needs a tick and nothing else: here classical players only, eager and compiled agree."""
    trainer = make_trainer(2)
    engine = Engine(trainer.tick_function, 2, chunk=8, compile=False)
    result = engine.run(trainer.tick_state(), trainer.running)
    assert result.state.steps.tolist() == [8, 8] or bool(result.ended.any())
    assert math.isfinite(float(result.state.episode_return.sum()))


@pytest.mark.parametrize(("overrides", "state_key"), [
    (["method=qlearning"], "alpha"),  # α = i^-0.7: a pow
    (["method=facl", "method.lr_decay=0.99", "method.exploration_std_decay=0.99"], "critic_lr"),  # start × f^(i−1)
    (["game=multi_pursuer", "game.pursuers=3"], None),  # ring starts: cos and sin of a drawn angle
])
def test_episode_starts_and_resets_between_chunks_do_not_depend_on_the_batch(overrides, state_key):
    """What the trainer computes eagerly between chunks runs on the padded lanes too: learners 0 and 16 of a batch
    of 17 get their single runs' schedules and starts bit for bit at every episode (eager kernels round a short
    tensor's ``pow`` or ``cos``, or a longer one's tail, apart from its vector body: learner 0 of 17 and the single
    run differed in the last bit from episode 26 or 85 on in the schedules of the first two cases, which fail
    without the padding; the multi-pursuer ring starts' ``cos``/``sin`` agreed even unpadded, so that case guards
    the resets rather than reproducing a difference)."""
    from conftest import compose

    from fuzzytorch.training import to_config

    batch = Trainer(to_config(compose([*overrides, "learners=17", "seed=0"])))
    singles = {k: Trainer(to_config(compose([*overrides, "learners=1", f"seed={k}"]))) for k in (0, 16)}
    assert batch.lanes == 32 and all(single.lanes == 16 for single in singles.values())
    trainers = [batch, *singles.values()]
    for episode in range(1, 300, 3):
        for trainer in trainers:
            trainer.episode.fill_(episode)
            trainer._restart(torch.ones(trainer.L, dtype=torch.bool))
        for k, single in singles.items():
            for role in batch.learning:
                if state_key is not None:
                    assert batch.agents[role].state()[state_key][k].item() == \
                        single.agents[role].state()[state_key][0].item(), (episode, role)
            for a, b in zip(tree_flatten(batch.state)[0], tree_flatten(single.state)[0], strict=True):
                assert torch.equal(a[k], b[0]), episode
