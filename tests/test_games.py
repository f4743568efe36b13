"""The pursuit-evasion games: exact reproduction of the paper's classical rows, and the core's contracts."""

import doctest
import math

import pytest
import torch

import fuzzytorch.games.core
import fuzzytorch.games.evaluation
import fuzzytorch.games.strategies
from fuzzytorch import paper
from fuzzytorch.games import (
    BatchedGame,
    ClassicalEvader,
    ClassicalPursuer,
    GameState,
    PursuitEvasion,
    capture_times,
    car_step,
    classical_policies,
    min_turning_radius,
    select_state,
    wrap_angle,
)

TABLE_II_STARTS = paper.EVALUATION_STARTS[1]
TABLE_II = list(paper.CAPTURE_TIMES[1]["classical"].values())  # the classical pursuer's capture times (s)
TABLE_IV_STARTS = paper.EVALUATION_STARTS[2]


def classical_times(game: PursuitEvasion, starts, **kwargs):
    return capture_times(game, *classical_policies(game), starts, **kwargs)


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_table_ii_classical_row_is_reproduced_exactly(dtype):
    """Case 1, classical pursuer (17)-(18) against the evader running along the LOS: Table II's first row."""
    game = PursuitEvasion(case=1)
    assert classical_times(game, TABLE_II_STARTS, dtype=dtype) == TABLE_II


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_table_iv_printed_model_gives_our_measured_times(dtype):
    """Case 2 with eqs. (42)-(46) exactly as printed gives 8.8, 7.3, 5.6, 6.2 s.

    The paper's printed Table IV row (10.3, 9.1, 7.3, 8.0 s) is NOT reproduced by the printed model: slowed to
    cos(1) m/s while it turns, the evader never escapes, while the paper's times imply an escape and a capture
    on a second pass. This test pins what the faithful model gives; the model is not tuned to the table.
    Wrapping eq. (45)'s angle before clipping or not gives the same times.
    """
    game = PursuitEvasion(case=2)
    assert classical_times(game, TABLE_IV_STARTS, dtype=dtype) == [8.8, 7.3, 5.6, 6.2]


def test_case_3_is_case_1s_game():
    game = PursuitEvasion(case=3)
    assert not game.slow_when_turning
    assert classical_times(game, TABLE_II_STARTS) == TABLE_II


@pytest.mark.parametrize("case", [1, 2])
def test_mirror_start_gives_the_same_capture_time(case):
    game = PursuitEvasion(case=case)
    starts = [(-6.0, 7.0), (2.0, 4.0), (-4.0, 6.0), (5.0, 4.0), (8.0, 1.5), (-3.0, 9.0), (0.5, 6.0)]
    mirrored = [(x, -y) for x, y in starts]
    times = classical_times(game, starts)
    assert all(t is not None for t in times)
    assert classical_times(game, mirrored) == times


@pytest.mark.parametrize("case", [1, 2])
def test_batched_games_give_exactly_the_times_of_single_games(case):
    game = PursuitEvasion(case=case)
    generator = torch.Generator().manual_seed(case)
    starts = torch.rand(24, 2, generator=generator, dtype=torch.float64) * 20.0 - 10.0
    batched = classical_times(game, starts)
    singles = [classical_times(game, start) for start in starts]  # batch shape ()
    assert batched == singles
    assert sum(t is not None for t in batched) >= 20


def test_learner_dimension_plays_every_start_for_every_learner():
    game = PursuitEvasion(case=1)
    gains = torch.tensor([1.0, 0.5, 2.0], dtype=torch.float64)

    def learned_pursuer(obs):  # a policy with a leading learner dimension: (L, S, 4) -> (L, S)
        assert obs.shape == (3, 4, 4)
        return gains[:, None] * obs[..., 0]

    _, evader = classical_policies(game)
    times = capture_times(game, learned_pursuer, evader, TABLE_II_STARTS, learners=3)
    assert len(times) == 3 and all(len(row) == 4 for row in times)
    assert times[0] == TABLE_II  # gain 1 before clipping is the classical pursuer
    assert times[1] != times[0]
    for k in range(3):
        single = capture_times(game, lambda obs, k=k: gains[k] * obs[..., 0], evader, TABLE_II_STARTS)
        assert times[k] == single


def test_paths_hold_still_after_capture():
    game = PursuitEvasion(case=1)
    times, paths = classical_times(game, [(2.0, 4.0), (-7.0, -7.0)], return_paths=True)
    assert times == [4.5, 10.4]
    n = 104  # steps played: until the last capture
    assert paths.pursuer.shape == paths.evader.shape == (2, n + 1, 2)
    assert paths.evader[0, 0].tolist() == [2.0, 4.0] and paths.pursuer[0, 0].tolist() == [0.0, 0.0]
    assert torch.equal(paths.pursuer[0, 45:], paths.pursuer[0, 45].expand(n + 1 - 45, 2))
    assert not torch.equal(paths.pursuer[0, 44], paths.pursuer[0, 45])
    gap = (paths.evader - paths.pursuer).norm(dim=-1)
    assert gap[0, 45] < game.capture_radius <= gap[0, 44]
    assert gap[1, -1] < game.capture_radius <= gap[1, -2]


def test_time_limit_truncates_and_is_kept_apart_from_capture():
    game = PursuitEvasion(max_steps=20)
    state = game.initial_state(torch.tensor([[-7.0, -7.0], [0.15, 0.0]], dtype=torch.float64))
    pursuer, evader = classical_policies(game)
    ever_terminated = torch.zeros(2, dtype=torch.bool)
    for _ in range(20):
        obs_p, obs_e = game.observe_both(state)
        result = game.step(state, pursuer(obs_p), evader(obs_e))
        assert not (result.terminated & result.truncated).any()
        state = select_state(ever_terminated, state, result.state)  # the caught game holds still
        ever_terminated |= result.terminated
        if state.steps[0] < 20:
            assert not result.truncated[0]
    assert ever_terminated.tolist() == [False, True]  # the near evader is caught at the first step
    assert state.steps.tolist() == [20, 1]
    assert result.truncated.tolist() == [True, False]
    assert classical_times(game, [(-7.0, -7.0), (0.15, 0.0)]) == [None, 0.1]


def test_capture_at_the_last_step_is_a_termination_not_a_truncation():
    start = torch.tensor([2.0, 4.0], dtype=torch.float64)  # captured at step 45 (4.5 s)
    game = PursuitEvasion(max_steps=45)
    state = game.initial_state(start)
    pursuer, evader = classical_policies(game)
    for _ in range(45):
        obs_p, obs_e = game.observe_both(state)
        result = game.step(state, pursuer(obs_p), evader(obs_e))
        state = result.state
    assert bool(result.terminated) and not bool(result.truncated)
    assert classical_times(game, [(2.0, 4.0)]) == [4.5]
    assert classical_times(PursuitEvasion(max_steps=44), [(2.0, 4.0)]) == [None]


def test_reward_of_one_hand_computed_step_is_eq_37():
    game = PursuitEvasion(case=1)
    state = game.initial_state(torch.tensor([3.0, 4.0], dtype=torch.float64))
    result = game.step(
        state, torch.tensor(0.5, dtype=torch.float64), torch.tensor(-0.25, dtype=torch.float64)
    )
    theta_p = 0.1 * 2.0 / 0.3 * math.tan(0.5)  # eq. (15), heading first
    xp, yp = 0.2 * math.cos(theta_p), 0.2 * math.sin(theta_p)
    theta_e = 0.1 * 1.0 / 0.3 * math.tan(-0.25)
    xe, ye = 3.0 + 0.1 * math.cos(theta_e), 4.0 + 0.1 * math.sin(theta_e)
    expected = (5.0 - math.hypot(xe - xp, ye - yp)) / ((2.0 + 1.0) * 0.1)  # eqs. (34)-(37)
    assert result.reward_p.item() == pytest.approx(expected, rel=1e-12)
    assert result.reward_p.item() == pytest.approx(0.38697, abs=1e-5)
    new = result.state
    assert [new.x_p.item(), new.y_p.item(), new.theta_p.item()] == pytest.approx([xp, yp, theta_p], rel=1e-14)
    assert [new.x_e.item(), new.y_e.item(), new.theta_e.item()] == pytest.approx([xe, ye, theta_e], rel=1e-14)
    assert new.steps.item() == 1 and new.steps.dtype == torch.int64


def test_case_2_cars_slow_while_turning():
    zero = torch.zeros((), dtype=torch.float64)
    steer = torch.tensor(0.4, dtype=torch.float64)
    x, y, theta = car_step(zero, zero, zero, steer, 2.0, 0.3, 0.1, slow_when_turning=True)
    v = 2.0 * math.cos(0.4)  # eq. (43)
    heading = 0.1 * v / 0.3 * math.tan(0.4)  # eq. (42)
    assert [x.item(), y.item(), theta.item()] == pytest.approx(
        [0.1 * v * math.cos(heading), 0.1 * v * math.sin(heading), heading], rel=1e-14
    )
    x1, _, _ = car_step(zero, zero, zero, steer, 2.0, 0.3, 0.1)
    assert x1.item() > x.item()


def test_steering_is_clipped_inside_the_step_and_the_applied_value_returned():
    game = PursuitEvasion()
    state = game.initial_state(torch.tensor([[3.0, 4.0], [3.0, 4.0]], dtype=torch.float64))
    u_p = torch.tensor([2.0, -0.2], dtype=torch.float64)
    u_e = torch.tensor([-5.0, 0.7], dtype=torch.float64)
    result = game.step(state, u_p, u_e)
    assert result.u_p_applied.tolist() == [0.5, -0.2]
    assert result.u_e_applied.tolist() == [-1.0, 0.7]
    f64 = torch.float64
    clipped = game.step(state, torch.tensor([0.5, -0.2], dtype=f64), torch.tensor([-1.0, 0.7], dtype=f64))
    assert all(torch.equal(a, b) for a, b in zip(result.state, clipped.state, strict=True))


def test_delta_rate_is_zero_at_the_first_step_then_the_wrapped_difference():
    game = PursuitEvasion()
    state = game.initial_state(torch.tensor([-6.0, 7.0], dtype=torch.float64))
    obs_p, obs_e = game.observe_both(state)
    assert obs_p[1].item() == 0.0 and obs_e[1].item() == 0.0
    delta_p0, delta_e0 = obs_p[0].item(), obs_e[0].item()
    assert delta_p0 == pytest.approx(math.atan2(7.0, -6.0))
    pursuer, evader = classical_policies(game)
    state = game.step(state, pursuer(obs_p), evader(obs_e)).state
    obs_p1, obs_e1 = game.observe_both(state)
    assert obs_p1[1].item() == pytest.approx((obs_p1[0].item() - delta_p0) / 0.1, rel=1e-12)
    assert obs_e1[1].item() == pytest.approx((obs_e1[0].item() - delta_e0) / 0.1, rel=1e-12)
    assert obs_p1[1].item() != 0.0


def test_delta_rate_wraps_across_plus_minus_pi():
    game = PursuitEvasion()
    # The evader just behind the pursuer, below its axis: LOS = atan2(-0.05, -5) = -pi + 0.01.
    state = game.initial_state(torch.tensor([-5.0, -0.05], dtype=torch.float64))
    state = state._replace(delta_p_prev=torch.tensor(math.pi - 0.01, dtype=torch.float64))
    obs = game.observe(state, "pursuer")
    delta = math.atan2(-0.05, -5.0)
    assert obs[0].item() == pytest.approx(delta)
    assert obs[1].item() == pytest.approx((delta + math.pi + 0.01) / 0.1)  # about +0.2 rad/s, not -62
    assert abs(obs[1].item()) < 1.0


def test_wrap_angle():
    angles = [0.0, 3 * math.pi / 2, -3 * math.pi / 2, math.pi - 1e-9, 7 * math.pi + 0.5, -math.pi]
    expected = [0.0, -math.pi / 2, math.pi / 2, math.pi - 1e-9, -math.pi + 0.5, -math.pi]
    assert wrap_angle(torch.tensor(angles, dtype=torch.float64)).tolist() == pytest.approx(
        expected, abs=1e-12
    )
    big = wrap_angle(torch.linspace(-50.0, 50.0, 1001, dtype=torch.float64))
    assert bool(((big >= -math.pi) & (big < math.pi)).all())


def test_observations_of_both_players():
    game = PursuitEvasion()
    state = game.initial_state(torch.tensor([[3.0, 4.0]], dtype=torch.float64))
    state = state._replace(theta_p=torch.tensor([0.3]).double(), theta_e=torch.tensor([-2.9]).double())
    obs_p = game.observe(state, "pursuer")
    obs_e = game.observe(state, "evader")
    los = math.atan2(4.0, 3.0)
    assert obs_p.shape == obs_e.shape == (1, 4)
    assert obs_p[0, 0].item() == pytest.approx(los - 0.3)
    assert obs_e[0, 0].item() == pytest.approx(los + 2.9 - 2 * math.pi)  # wrapped
    assert obs_p[0, 2].item() == obs_e[0, 2].item() == pytest.approx(5.0)
    assert obs_p[0, 3].item() == pytest.approx(-3.2 + 2 * math.pi)  # wrap(theta_e - theta_p)
    assert obs_e[0, 3].item() == pytest.approx(3.2 - 2 * math.pi)  # wrap(theta_p - theta_e)
    both = game.observe_both(state)
    assert torch.equal(both[0], obs_p) and torch.equal(both[1], obs_e)
    with pytest.raises(ValueError, match="player"):
        game.observe(state, "referee")


def test_classical_strategies():
    obs = torch.tensor([[0.3, 9.0, 5.0, 0.0], [-0.9, 0.0, 5.0, 0.0], [1.7, 0.0, 0.4, 2.0]])
    assert ClassicalPursuer(0.5)(obs).tolist() == pytest.approx([0.3, -0.5, 0.5])  # eq. (17)
    assert ClassicalEvader(case=1, max_steer=1.0)(obs).tolist() == pytest.approx([0.3, -0.9, 1.0])
    # Case 2: at 0.4 m < d = 0.549 m the evader turns to wrap(theta_p + pi - theta_e) = wrap(2 + pi) = -1.14.
    assert ClassicalEvader(case=2, max_steer=1.0)(obs).tolist() == pytest.approx([0.3, -0.9, -1.0])
    loose = ClassicalEvader(case=2, max_steer=1.5)(obs[2:])
    assert loose.item() == pytest.approx(2.0 + math.pi - 2 * math.pi)
    pursuer, evader = classical_policies(PursuitEvasion(case=2, pursuer_max_steer=0.4))
    assert pursuer.max_steer == 0.4 and evader.case == 2
    assert evader.turn_distance == pytest.approx(0.3 / math.tan(0.4)) == min_turning_radius(0.3, 0.4)  # (46)
    with pytest.raises(ValueError, match="max_steer"):
        ClassicalPursuer(2.0)
    with pytest.raises(ValueError, match="case"):
        ClassicalEvader(case=4)


def test_mask_reset_resets_only_masked_games():
    game = PursuitEvasion()
    starts = torch.tensor([[3.0, 4.0], [-6.0, 7.0], [2.0, -5.0]], dtype=torch.float64)
    state = game.initial_state(starts)
    for _ in range(5):
        obs_p, obs_e = game.observe_both(state)
        state = game.step(state, obs_p[..., 0], obs_e[..., 0]).state
    new_starts = torch.tensor([[1.0, 1.0], [9.0, 9.0], [-1.0, -1.0]], dtype=torch.float64)
    mask = torch.tensor([False, True, False])
    reset = game.reset(state, mask, new_starts)
    fresh = game.initial_state(new_starts)
    for name, after, before, new in zip(GameState._fields, reset, state, fresh, strict=True):
        assert torch.equal(after[1], new[1]), name
        assert torch.equal(after[[0, 2]], before[[0, 2]]), name
    assert reset.steps.tolist() == [5, 0, 5]
    assert game.observe(reset, "pursuer")[1, 1].item() == 0.0


def test_select_state_holds_done_games_still():
    game = PursuitEvasion()
    state = game.initial_state(torch.tensor([[3.0, 4.0], [-6.0, 7.0]], dtype=torch.float64))
    obs_p, obs_e = game.observe_both(state)
    stepped = game.step(state, obs_p[..., 0], obs_e[..., 0]).state
    held = select_state(torch.tensor([True, False]), state, stepped)
    assert held.x_p.tolist() == [state.x_p[0].item(), stepped.x_p[1].item()]
    assert held.steps.tolist() == [0, 1]


def test_batched_game_wrapper():
    starts = torch.tensor([[2.0, 4.0], [-7.0, -7.0]], dtype=torch.float64)
    env = BatchedGame(PursuitEvasion(), starts)
    pursuer, evader = classical_policies(env.game)
    for _ in range(45):
        result = env.step(pursuer(env.observe("pursuer")), evader(env.observe("evader")))
    assert result.terminated.tolist() == [True, False]
    state = env.reset(mask=result.terminated)
    assert state.steps.tolist() == [0, 45] and state.x_e[0].item() == 2.0
    state = env.reset(starts=torch.tensor([[1.0, 2.0], [3.0, 4.0]]))
    assert state.steps.tolist() == [0, 0] and state.x_e.dtype == torch.float64
    assert env.state.y_e.tolist() == [2.0, 4.0]


def test_dtype_and_batch_shape_follow_the_starts():
    game = PursuitEvasion(case=2)
    state = game.initial_state(torch.zeros(3, 5, 2, dtype=torch.float32) + torch.tensor([4.0, 1.0]))
    obs = game.observe(state, "evader")
    assert obs.shape == (3, 5, 4) and obs.dtype == torch.float32
    result = game.step(state, obs[..., 0], obs[..., 0])
    assert all(t.shape == (3, 5) for t in result.state)
    assert result.state.x_p.dtype == result.reward_p.dtype == torch.float32
    assert result.terminated.dtype == result.truncated.dtype == torch.bool


def test_step_traces_into_one_graph():
    """No graph break in a tick (observe both, classical policies, step), so fullgraph compilation works."""
    game = PursuitEvasion(case=2)
    pursuer, evader = classical_policies(game)

    def tick(state):
        obs_p, obs_e = game.observe_both(state)
        result = game.step(state, pursuer(obs_p), evader(obs_e))
        return game.reset(result.state, result.terminated | result.truncated, torch.ones_like(obs_p[..., :2]))

    state = game.initial_state(torch.tensor([[-7.0, 5.0], [3.0, 5.0]], dtype=torch.float64))
    compiled = torch.compile(tick, fullgraph=True, backend="eager")
    for a, b in zip(compiled(state), tick(state), strict=True):
        assert torch.equal(a, b)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"pursuer_speed": 0.0}, "pursuer_speed"),
        ({"evader_speed": -1.0}, "evader_speed"),
        ({"pursuer_wheelbase": 0.0}, "pursuer_wheelbase"),
        ({"evader_wheelbase": float("nan")}, "evader_wheelbase"),
        ({"pursuer_max_steer": 0.0}, r"pursuer_max_steer must be in \(0, pi/2\)"),
        ({"evader_max_steer": math.pi / 2}, "evader_max_steer"),
        ({"capture_radius": 0.0}, "capture_radius"),
        ({"time_step": 0.0}, "time_step"),
        ({"max_steps": 0}, "max_steps must be an integer >= 1"),
        ({"max_steps": 2.5}, "max_steps"),
        ({"case": 4}, r"case must be one of \{1, 2, 3\}"),
        ({"case": True}, "case"),
        ({"pursuer_start": (1.0,)}, "pursuer_start"),
        ({"capture": "continuous"}, r"capture must be one of \['sampled', 'swept'\]"),
    ],
)
def test_invalid_parameters_raise_naming_the_parameter(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PursuitEvasion(**kwargs)


def test_parameters_are_plain_python_numbers():
    game = PursuitEvasion(case=2, pursuer_speed=3, max_steps=100.0)
    assert type(game.pursuer_speed) is float and type(game.max_steps) is int
    assert game.turn_distance == pytest.approx(0.3 / math.tan(0.5))
    assert game.max_distance_change == pytest.approx(0.4)  # eq. (36): (3 + 1) * 0.1
    assert game.duration == 10.0
    with pytest.raises(AttributeError):
        game.case = 1


@pytest.mark.parametrize(
    "module",
    [fuzzytorch.games, fuzzytorch.games.core, fuzzytorch.games.strategies, fuzzytorch.games.evaluation],
)
def test_docstring_examples_run(module):
    failures, tried = doctest.testmod(module, extraglobs={"torch": torch, "math": math})
    assert failures == 0 and tried > 0


# ---------------------------------------------------------------------------------------------- swept capture
def _one_step(capture: str, evader: tuple[float, float], evader_heading: float) -> tuple[bool, float]:
    """One step of a pursuer at the origin (heading 0) and the evader at ``evader``, both going straight."""
    game = PursuitEvasion(capture=capture)
    zero = torch.zeros((), dtype=torch.float64)
    state = game.initial_state(torch.tensor(evader, dtype=torch.float64))._replace(
        theta_e=torch.tensor(evader_heading, dtype=torch.float64))
    result = game.step(state, zero, zero)
    return bool(result.terminated), float(torch.hypot(result.state.x_e - result.state.x_p,
                                                       result.state.y_e - result.state.y_p))


def test_swept_capture_catches_a_pass_through_the_capture_disc_that_sampling_misses():
    # The pursuer moves (0, 0) -> (0.2, 0), the evader (0.15, 0.08) -> (0.05, 0.08): 0.17 m apart at both samples,
    # but 0.08 m apart when their x coincide (relative x 0.15 -> -0.15, relative y 0.08 throughout).
    assert _one_step("sampled", (0.15, 0.08), math.pi) == (False, pytest.approx(0.17))
    assert _one_step("swept", (0.15, 0.08), math.pi)[0]
    # 0.12 m to the side: the closest approach is 0.12 m, no capture either way
    assert not _one_step("swept", (0.15, 0.12), math.pi)[0]


def test_closest_approach_within_a_step():
    from fuzzytorch.games.core import closest_approach

    t = torch.tensor
    assert float(closest_approach(t(0.15), t(0.08), t(-0.15), t(0.08))) == pytest.approx(0.08)
    assert float(closest_approach(t(3.0), t(4.0), t(3.0), t(4.0))) == pytest.approx(5.0)  # kept their offset
    assert float(closest_approach(t(1.0), t(0.0), t(2.0), t(0.0))) == pytest.approx(1.0)  # moving apart: at t
    assert float(closest_approach(t(2.0), t(0.0), t(0.5), t(0.0))) == pytest.approx(0.5)  # approaching: at t + 1


@pytest.mark.parametrize("case", [1, 2])
def test_swept_capture_leaves_every_classical_capture_time_unchanged(case):
    """The paper's four starts of the case and a grid of 1-m spacing over [-10, 10]² (outside 1 m of the
    pursuer): the classical pair's capture times are the same with either capture test."""
    grid = [(float(x), float(y)) for x in range(-10, 11) for y in range(-10, 11) if x * x + y * y > 1]
    starts = (TABLE_II_STARTS if case == 1 else TABLE_IV_STARTS) + grid
    sampled = classical_times(PursuitEvasion(case=case), starts)
    swept = classical_times(PursuitEvasion(case=case, capture="swept"), starts)
    assert swept == sampled
    assert swept[:4] == (TABLE_II if case == 1 else [8.8, 7.3, 5.6, 6.2])
    assert None not in swept
