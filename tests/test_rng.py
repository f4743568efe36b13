"""The random streams are named in fuzzytorch.rng, never collide, and give exactly the draws they always gave."""

from __future__ import annotations

import itertools

import pytest
import torch
from conftest import compose

from fuzzytorch import rng
from fuzzytorch.training import Trainer, to_config

OBS = torch.tensor([[0.3, -0.2, 5.0, 0.1]] * 2, dtype=torch.float64)
# Computed before the stream ids were named (offsets +100, +3, +4, +10, +1000 written inline): seed 3, learners 2,
# case 3, steps (s, s + 5) for s in 0, 7, 1234; Dai's first critic weights; evader starts of episodes 1 and 9.
GOLDEN_ACTIONS = {
    ("qlfis", "pursuer"): [[-0.04271471531183936, 0.006388494342642911], [-0.008970509545618196, -0.0657262572761371],
                           [-0.11093714766354555, -0.06769636762491255]],
    ("qlfis", "evader"): [[0.03169720484179072, 0.07779400828060686], [-0.002878392565721153, 0.017913082274056556],
                          [0.05506890664579722, -0.03658821983365405]],
    ("qlearning", "pursuer"): [[-1 / 3, 0.0], [0.5, 0.5], [-1 / 3, 1 / 3]],
    ("qlearning", "evader"): [[-1 / 3, 0.0], [2 / 3, -1.0], [-1 / 3, -2 / 3]],
    ("dai", "pursuer"): [[-0.053393394139799204, 0.00798561792830364], [-0.011213136932022746, -0.08215782159517138],
                         [-0.13867143457943196, -0.08462045953114068]],
    ("dai", "evader"): [[0.0396215060522384, 0.09724251035075858], [-0.0035979907071514413, 0.022391352842570697],
                        [0.06883613330724653, -0.045735274792067564]],
}
GOLDEN_DAI_WEIGHTS = {
    "pursuer": [0.15610102442623364, 0.232324055811143, 0.04381209387344787, 0.05432538232626988, 0.11899772743304507,
                -0.055811175905869315, -0.28904913668473614, 0.20707868321531128, -0.30737959165063045,
                0.09982642832830892, 0.0795084742791887, -0.10293445551682977, -0.06892151521842928,
                -0.14697291392461675],
    "evader": [-0.018478079672122293, -0.11433926707898222, -0.05768285970430627, 0.07905654982960714,
               -0.08036670689902896, -0.04882092810271746, 0.011160875710761605, -0.1250173396918654,
               -0.06912770390342414, -0.09372827724450743, -0.009182508162918771, 0.009223794439328867,
               0.08945978160138449, -0.1026234801200735],
}


RTOL = 64 * torch.finfo(torch.float64).eps
# The integer bits behind the draws above (seed 3, learners 2, counters (s, s + 5) for s in 0, 7, 1234) of the
# pursuer's and evader's exploration, ε-greedy and random-action streams: integers, so exact on every CPU.
GOLDEN_BITS = {1: [[2169728317, 4281254393], [3759423778, 2643034463], [1619612440, 2562429550]],
               101: [[3818131210, 1297477710], [2410943101, 1058098609], [2557331752, 1080978610]],
               104: [[1036358215, 725619838], [1507696394, 3108832627], [2333889062, 2039850106]],
               105: [[1833898565, 1487620270], [2230311459, 2607279199], [1174501512, 1285572156]]}


def _golden(values: list) -> torch.Tensor:
    return torch.tensor(values, dtype=torch.float64)


def test_every_stream_draws_the_integer_bits_it_drew_before_the_ids_were_named():
    keys = rng.learner_keys(3, 2)
    for stream, golden in GOLDEN_BITS.items():
        bits = [rng.random_bits(keys, stream, torch.tensor([s, s + 5])).tolist() for s in (0, 7, 1234)]
        assert bits == golden, stream  # integers: bit for bit


@pytest.mark.parametrize("method", ["qlfis", "qlearning", "dai"])
def test_every_stream_draws_what_it_drew_before_the_ids_were_named(method):
    extra = ["method.epsilon=1.0"] if method == "qlearning" else []  # every action a random one: stream 5 / 105
    trainer = Trainer(to_config(compose(["game=case3", f"method={method}", "learners=2", "seed=3", *extra])))
    for role in ("pursuer", "evader"):
        agent = trainer.agents[role]
        actions = torch.stack([agent.act(agent.state(), OBS, torch.tensor([s, s + 5])) for s in (0, 7, 1234)])
        # The stream bits are integers, exact on every CPU; a float made from them may differ in its last bit with
        # the CPU's vector code (libm, FMA), so floats are compared to a few ulps.
        torch.testing.assert_close(actions, _golden(GOLDEN_ACTIONS[method, role]), rtol=RTOL, atol=0, msg=role)
        if method == "dai":
            weights = torch.cat([agent.critic.hidden_weight[:, :2, :2].flatten(),
                                 agent.critic.output_weight[:, :3].flatten()])
            torch.testing.assert_close(weights, _golden(GOLDEN_DAI_WEIGHTS[role]), rtol=RTOL, atol=0)
    assert trainer._starts_for(torch.tensor([1, 9])).tolist() == [[-3.75, 8.75], [8.75, -8.75]]


def test_stream_ids_are_the_old_offsets_and_never_collide():
    assert (rng.role_stream("pursuer"), rng.role_stream("evader")) == (1, 101)
    assert [rng.stream_for(rng.role_stream("evader"), kind)
            for kind in (rng.EPSILON_GREEDY, rng.RANDOM_ACTION, rng.CRITIC_INIT)] == [104, 105, 111]
    kinds = (rng.EXPLORATION, rng.EPSILON_GREEDY, rng.RANDOM_ACTION, rng.CRITIC_INIT)
    per_role = [rng.role_stream(role, kind) for role, kind in itertools.product(("pursuer", "evader"), kinds)]
    used = [rng.EVADER_START, *per_role]
    used += [s + rng.SECOND_UNIFORM_OFFSET for s in used]  # normal() draws its second uniform there
    assert len(set(used)) == len(used)
    with pytest.raises(ValueError, match="role must be"):
        rng.role_stream("referee")


def test_the_streams_of_a_game_of_many_roles_never_collide():
    """32 pursuers and an evader (game=multi_pursuer's largest): every role's streams of every kind, their
    Box–Muller second uniforms and the streams of no role are all distinct; the first ten roles keep the old ids."""
    roles = (*(f"pursuer_{i}" for i in range(32)), "evader")
    kinds = (rng.EXPLORATION, rng.EPSILON_GREEDY, rng.RANDOM_ACTION, rng.CRITIC_INIT)
    used = [rng.EVADER_START, rng.GAME_START, rng.KMEANS_INIT]
    used += [rng.role_stream(role, kind, roles) for role, kind in itertools.product(roles, kinds)]
    used += [s + rng.SECOND_UNIFORM_OFFSET for s in used]
    assert len(set(used)) == len(used)
    assert [rng.role_stream(role, rng.EXPLORATION, roles) for role in roles[:10]] == [1 + 100 * i for i in range(10)]
    assert all(rng.stream_for(rng.role_stream(r, rng.EXPLORATION, roles), k) == rng.role_stream(r, k, roles)
               for r, k in itertools.product(roles, kinds))
