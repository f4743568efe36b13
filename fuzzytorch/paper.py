"""The numbers of Desouky & Schwartz (2011) that the library reproduces or compares itself with, in one place.

Everything here is read from the paper, never computed: the parameters of §6 (which the defaults of
:class:`~fuzzytorch.games.PursuitEvasion`, the ``conf/`` files and the method schemas equal, as
``tests/test_paper.py`` checks), the evaluation starts and capture times of Tables II and IV, the learning times of
Tables II, IV and VII, the decision tables I, III, V and VI, and which figure shows what.  The end-of-run table, the
configuration, the report and the tests import them from here.
"""

from __future__ import annotations

Start = tuple[float, float]

# §6.1: the game of two cars (speeds m/s, wheelbases m, steering limits rad, time step s, capture radius m) and
# its 60 s limit in steps of T.
GAME = {"pursuer_speed": 2.0, "pursuer_wheelbase": 0.3, "pursuer_max_steer": 0.5, "evader_speed": 1.0,
        "evader_wheelbase": 0.3, "evader_max_steer": 1.0, "time_step": 0.1, "capture_radius": 0.1, "max_steps": 600}
# §6: "Max. Episodes" and the number of training starts ("randomly chosen from a set of 64 positions").
EPISODES = 1000
TRAINING_STARTS = 64
# §6.2: QLFIS (γ, λ; η of eq. (38) and ξ of eq. (39) from start to end; σ_n).
QLFIS = {"gamma": 0.95, "lam": 0.9, "critic_lr_start": 0.1, "critic_lr_end": 0.01, "actor_lr_start": 0.01,
         "actor_lr_end": 0.001, "exploration_std": 0.08}
# §6.3: Q(λ)-learning only (γ, λ; α = (1/i)^0.7, eq. (40); ε = 0.1/i, eq. (41)) and Dai et al. (σ_n = 0.1/i, a
# 7-21-1 network; the rest as QLFIS).
QLEARNING = {"gamma": 0.5, "lam": 0.3, "alpha_power": 0.7, "epsilon": 0.1}
DAI = {"exploration_std": 0.1, "hidden_units": 21}

# The evaluation starts of the evader (m): Table II for cases 1 and 3, Table IV for case 2.
EVALUATION_STARTS: dict[int, list[Start]] = {
    1: [(-6.0, 7.0), (-7.0, -7.0), (2.0, 4.0), (3.0, -8.0)],
    2: [(-7.0, 5.0), (-4.0, -6.0), (3.0, 5.0), (5.0, -4.0)],
    3: [(-6.0, 7.0), (-7.0, -7.0), (2.0, 4.0), (3.0, -8.0)],
}
CAPTURE_TABLE = {1: "Table II", 2: "Table IV"}
# Capture times (s) by case, method and evader start: Table II (case 1) and Table IV (case 2).
CAPTURE_TIMES: dict[int, dict[str, dict[Start, float]]] = {
    case: {method: dict(zip(EVALUATION_STARTS[case], values, strict=True)) for method, values in rows.items()}
    for case, rows in {
        1: {"classical": (9.6, 10.4, 4.5, 8.5), "qlearning": (12.6, 15.6, 8.5, 11.9), "dai": (10.9, 12.9, 4.7, 9.1),
            "qlfis": (10.0, 10.7, 4.6, 8.8)},
        2: {"classical": (10.3, 9.1, 7.3, 8.0), "qlearning": (15.6, 14.3, 12.4, 12.9), "dai": (12.4, 11.3, 9.1, 9.8),
            "qlfis": (10.6, 9.3, 7.4, 8.1)},
    }.items()
}

# Learning time (s) of one learner, 1000 episodes, MATLAB on a 2.0 GHz Core 2 Duo: Tables II, IV and VII.
LEARNING_TIMES = {
    1: {"qlearning": 32.0, "dai": 258.6, "qlfis": 65.2},
    2: {"qlearning": 76.7, "dai": 323.2, "qlfis": 136.6},
    3: {"qlearning": 62.8, "dai": 137.0, "qlfis": 110.3},
}
LEARNING_TABLE = {1: "Table II", 2: "Table IV", 3: "Table VII"}

# QLFIS's learned consequents (rows δ = N, Z, P; columns δ̇ = N, Z, P) by case and role.
DECISION_TABLES: dict[tuple[int, str], tuple[str, list[list[float]]]] = {
    (1, "pursuer"): ("Table I", [[-0.5452, -0.2595, -0.0693], [-0.2459, 0.0600, 0.2299], [0.0235, 0.3019, 0.5594]]),
    (2, "pursuer"): ("Table III", [[-1.2211, -0.4285, -0.6713], [0.0014, -0.0001, 0.0422],
                                   [0.5187, 0.4481, 1.3302]]),
    (3, "pursuer"): ("Table V", [[-1.2990, -0.6134, -0.4064], [-0.3726, -0.0097, 0.3147],
                                 [0.3223, 0.5763, 0.9906]]),
    (3, "evader"): ("Table VI", [[-1.4827, -0.4760, -0.0184], [-0.5365, -0.0373, 0.5500],
                                 [-0.0084, 0.4747, 1.1182]]),
}
# The figures: membership functions after learning by (case, role); paths by (case, method).
MF_FIGURES = {(1, "pursuer"): "Fig. 6", (2, "pursuer"): "Fig. 7", (3, "pursuer"): "Fig. 9", (3, "evader"): "Fig. 10"}
PATH_FIGURES = {(2, "qlfis"): "Fig. 8", (3, "qlearning"): "Fig. 11", (3, "dai"): "Fig. 12", (3, "qlfis"): "Fig. 13"}
