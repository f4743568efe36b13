"""Why final QLFIS controllers collapse: per-episode internals of every learner, and the figure of docs/ablation.md.

    python scripts/diagnose_collapse.py --out docs/ablation                  # case 1, 64 learners, as printed
    python scripts/diagnose_collapse.py --out /tmp/d --show 7,1 method.tune_inputs=false

It trains QLFIS through the library's engine (compiled, all learners at once) with a diagnostic agent: the
printed :class:`~fuzzytorch.agents.qlfis.QLFISAgent`, whose ``learn`` additionally sums, over each episode, the
actor's consequent update of eq. (31), ``ξ Δ (u_c − u)/σ_n w̄_l``, split into the three terms of the TD error
Δ = r + γ Q(s', FLC(s')) − Q(s, a) of eq. (5); the share of clipped actions; the mean Q and |Δ|.  At each of
a learner's episode ends it keeps the actor's consequents, centres and widths and the spread of the critic's sets.
The dynamics are the printed ones: the diagnostic sums are outputs only.

Writes ``diagnosis.npz`` (everything, per learner and episode), ``collapse.png`` (a collapsing learner beside a
healthy one) and ``diagnosis.md`` (per collapsed learner: when it stopped capturing, when its actions saturated,
and which term moved the consequent that changed most).  Trailing ``key=value`` arguments are Hydra overrides.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fuzzytorch.agents import QLFISAgent, QLFISConfig, register_method  # noqa: E402
from fuzzytorch.agents.base import State, Transition  # noqa: E402
from fuzzytorch.training import Trainer, register_configs, to_config  # noqa: E402

TERMS = ("r", "gamma_q_next", "minus_q")  # the three terms of eq. (5)
SCALARS = ("ticks", "clipped", "q", "td_abs")


@dataclasses.dataclass
class DiagnosticConfig(QLFISConfig):
    """QLFIS's options; the agent is the printed one plus diagnostic sums."""

    name: str = "qlfis_diagnostic"


class DiagnosticQLFIS(QLFISAgent):
    """QLFIS (any options) that also sums, per episode, the actor's consequent update split by the terms of Δ."""

    def __init__(self, cfg, learners, keys, max_steer, episodes, dtype=torch.float64, device="cpu", stream=1):
        super().__init__(cfg, learners, keys, max_steer, episodes, dtype, device, stream)
        rules = self.actor.n_rules
        self.register_buffer("diag_scalars", torch.zeros(learners, len(SCALARS), dtype=dtype))
        self.register_buffer("diag_terms", torch.zeros(learners, len(TERMS), rules, dtype=dtype))

    def begin_episode(self, state: State, mask: torch.Tensor, episode: torch.Tensor) -> State:
        new = super().begin_episode(state, mask, episode)
        for name in ("diag_scalars", "diag_terms"):
            keep = mask.view(-1, *([1] * (state[name].dim() - 1)))
            new[name] = torch.where(keep, torch.zeros_like(state[name]), state[name])
        return new

    def learn(self, state: State, t: Transition) -> tuple[State, torch.Tensor]:
        new, td_error = super().learn(state, t)
        cfg = self.cfg
        final = t.terminated if cfg.bootstrap_on_truncation else t.terminated | t.truncated
        next_q = self.q(state, t.next_obs, self.u(state, t.next_obs))
        next_q = cfg.gamma * torch.where(final, torch.zeros_like(next_q), next_q)
        q = self.q(state, t.obs, t.applied)
        u, du = self.actor_output_and_gradients(state, t.obs)
        firing = du["consequents"][..., 0]  # ∂u/∂K_l = w̄_l, eq. (25)
        explored = t.action if cfg.actor_action == "exploring" else t.applied
        on = (t.active & torch.isfinite(td_error)).to(q.dtype)
        step = (on * state["actor_lr"] * (explored - u) / state["noise_std"]).unsqueeze(-1) * firing  # eq. (31)
        terms = torch.stack([step * t.reward.unsqueeze(-1), step * next_q.unsqueeze(-1), -step * q.unsqueeze(-1)], 1)
        scalars = torch.stack([on, on * (t.action != t.applied).to(q.dtype), on * q, on * td_error.abs()], 1)
        new["diag_terms"] = state["diag_terms"] + terms
        new["diag_scalars"] = state["diag_scalars"] + scalars
        return new, td_error


register_method("qlfis_diagnostic", DiagnosticConfig, DiagnosticQLFIS)


def train(overrides: list[str]) -> dict[str, np.ndarray]:
    """Train with the diagnostic agent and return per-learner, per-episode records."""
    from hydra import compose, initialize_config_dir

    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        composed = compose("config", overrides=["learners=64", "eval.every=0", "train.progress=false",
                                                "train.compile=true", *overrides])
    cfg = to_config(composed)
    cfg.method = DiagnosticConfig(**{k: v for k, v in dataclasses.asdict(cfg.method).items() if k != "name"})
    torch.set_num_threads(1)
    trainer = Trainer(cfg)
    agent = trainer.agents["pursuer"]
    L, E = trainer.L, trainer.E
    rec = {"scalars": np.full((L, E, len(SCALARS)), np.nan), "terms": np.full((L, E, len(TERMS), 9), np.nan),
           "consequents": np.full((L, E, 9), np.nan), "centers": np.full((L, E, 2, 3), np.nan),
           "sigmas": np.full((L, E, 2, 3), np.nan), "critic_max_center": np.full((L, E), np.nan),
           "critic_min_sigma": np.full((L, E), np.nan)}
    while bool(trainer.running.any()):  # Trainer.train's loop, reading every learner at its episode end
        result = trainer.engine.run(trainer.tick_state(), trainer.running)
        if bool(result.bad.any()):
            trainer._freeze(result.bad)
        ended = result.ended & ~result.bad
        if bool(ended.any()):
            idx = ended.nonzero().view(-1)
            k, e = idx.numpy(), trainer.episode[idx].numpy() - 1
            s = agent.state()
            rec["scalars"][k, e] = s["diag_scalars"][idx].numpy()
            rec["terms"][k, e] = s["diag_terms"][idx].numpy()
            rec["consequents"][k, e] = s["actor.consequents"][idx, :, 0].numpy()
            rec["centers"][k, e] = s["actor.antecedent.centers"][idx].numpy()
            rec["sigmas"][k, e] = s["actor.antecedent.sigmas"][idx].numpy()
            rec["critic_max_center"][k, e] = s["critic.antecedent.centers"][idx].abs().flatten(1).max(1).values.numpy()
            rec["critic_min_sigma"][k, e] = s["critic.antecedent.sigmas"][idx].abs().flatten(1).min(1).values.numpy()
            trainer._end_episodes(ended, result.captured)
    rec["lengths"] = trainer.lengths.astype(float)
    rec["captured"] = (trainer.capture_step >= 0).astype(float)
    positions = cfg.evaluation_positions()
    times = trainer.evaluate({"pursuer": agent.policy()}, positions)
    rec["final_times"] = np.array([[np.nan if v is None else v for v in row] for row in times])
    rec["classical"] = np.array([v for v in trainer.evaluate({}, positions)[0]], dtype=float)
    return rec


def onsets(rec: dict[str, np.ndarray], k: int) -> tuple[int | None, int | None]:
    """(first episode of the run of episodes without capture that ends in saturation, first episode of 20 in a
    row with more than half the actions clipped), 0-based; (None, None) if the learner never saturated."""
    clipped = rec["scalars"][k, :, 1] / rec["scalars"][k, :, 0]
    E = clipped.shape[0]
    saturated = next((e for e in range(E - 20) if (clipped[e:e + 20] > 0.5).all()), None)
    if saturated is None:
        return None, None
    start = saturated
    while start > 0 and not rec["captured"][k, start - 1]:
        start -= 1
    return start, saturated


def summary(rec: dict[str, np.ndarray]) -> tuple[str, list[int]]:
    """A Markdown table over the learners whose final controller captures from no evaluation start."""
    collapsed = [k for k in range(rec["final_times"].shape[0]) if np.isnan(rec["final_times"][k]).all()]
    terms = rec["terms"]
    lines = [f"{len(collapsed)} of {rec['final_times'].shape[0]} final controllers capture from no evaluation "
             "start.", "",
             "| learner | last capture before the failure (episode) | saturated from (episode) | consequent that "
             "moved most | its change | from r | from γQ(s', FLC(s')) | from −Q(s, a) |",
             "|---|---|---|---|---|---|---|---|"]
    labels = [f"K({a},{b})" for a in "NZP" for b in "NZP"]
    for k in collapsed:
        start, sat = onsets(rec, k)
        if sat is None:
            lines.append(f"| {k} | — | never (its actions did not saturate) | | | | | |")
            continue
        window = slice(start, sat + 5)
        before = rec["consequents"][k, start - 1] if start > 0 else np.zeros(9)
        change = rec["consequents"][k, sat + 4] - before
        j = int(np.argmax(np.abs(change)))
        parts = np.nansum(terms[k, window, :, j], axis=0)
        lines.append(f"| {k} | {start or 'none'} | {sat + 1} | {labels[j]} | {change[j]:+.2f} | {parts[0]:+.3f} | "
                     f"{parts[1]:+.3f} | {parts[2]:+.3f} |")
    size = np.abs(terms)
    med = [float(np.nanmedian(size[:, :, i])) for i in range(3)]
    net = float(np.nanmedian(np.abs(terms.sum(2))))
    flat = [terms[:, :, i].reshape(-1) for i in range(3)]
    ok = np.isfinite(flat[1]) & np.isfinite(flat[2])
    corr = float(np.corrcoef(flat[1][ok], flat[2][ok])[0, 1])
    lines += ["", f"Over all learners, episodes and rules, the median size of an episode's consequent update from "
              f"each term: r {med[0]:.4f}, γQ(s', FLC(s')) {med[1]:.4f}, −Q(s, a) {med[2]:.4f}; of the net update "
              f"{net:.4f}; correlation of the two critic terms {corr:+.3f}."]
    return "\n".join(lines), collapsed


def figure(rec: dict[str, np.ndarray], learners: list[int], path: Path, zoom: bool = True) -> None:
    """Per learner (a column each): the δ = P and δ = N rows of the decision table, the share of clipped actions
    and the episodes without capture, the mean Q and |Δ|, and the cumulative update of the consequent that moved
    most at the collapse, split by the terms of eq. (5).  With ``zoom``, a last column repeats the first learner
    around its collapse."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = [(k, None) for k in learners]
    start, sat = onsets(rec, learners[0])
    if zoom and sat is not None:
        columns.append((learners[0], (max(0, start - 25), min(rec["consequents"].shape[1], sat + 20))))
    fig, axes = plt.subplots(4, len(columns), figsize=(5.6 * len(columns), 11), squeeze=False)
    episodes = np.arange(1, rec["consequents"].shape[1] + 1)
    for col, (k, window) in enumerate(columns):
        start, sat = onsets(rec, k)
        cons = rec["consequents"][k]
        span = slice(*window) if window else slice(None)
        x = episodes[span]
        ax = axes[0, col]
        for j in range(9):
            if j // 3 == 1:
                continue
            ax.plot(x, cons[span, j], lw=1.2, ls="-" if j >= 6 else "--", color=f"C{j % 3}",
                    label=f"K({'NZP'[j // 3]},{'NZP'[j % 3]})")
        ax.axhline(0.5, color="grey", ls=":", lw=1)
        ax.axhline(-0.5, color="grey", ls=":", lw=1)
        final = rec["final_times"][k]
        state = ("captures from no start" if np.isnan(final).all() else "captures from every start"
                 if np.isfinite(final).all() else "misses some starts")
        title = f"learner {k}: final controller {state}"
        ax.set_title(title if window is None else f"learner {k}, episodes {window[0] + 1}–{window[1]}")
        ax.set_ylabel("consequents of rows δ = P (—), N (- -)")
        ax.legend(fontsize=7, ncol=3)
        s = rec["scalars"][k]
        ax = axes[1, col]
        ax.plot(x, (s[:, 1] / s[:, 0])[span], color="tab:red", lw=1, label="share of clipped actions")
        missed = x[rec["captured"][k, span] == 0]
        ax.plot(missed, np.full(missed.shape, 1.04), "k|", ms=5, label="episode without capture")
        ax.set_ylim(-0.05, 1.1)
        ax.legend(fontsize=7, loc="center left")
        ax = axes[2, col]
        ax.plot(x, (s[:, 2] / s[:, 0])[span], lw=1, label="mean Q(s, a) over the episode")
        ax.plot(x, (s[:, 3] / s[:, 0] * 10)[span], lw=1, label="mean |Δ| × 10")
        ax.legend(fontsize=7)
        ax = axes[3, col]
        if sat is None:
            j = 7
        else:
            before = cons[start - 1] if start > 0 else np.zeros(9)
            j = int(np.argmax(np.abs(cons[min(sat + 4, len(episodes) - 1)] - before)))
        terms = np.nan_to_num(rec["terms"][k, :, :, j])
        base = 0 if window is None else window[0]
        for i, name in enumerate(("r", "γ Q(s', FLC(s'))", "− Q(s, a)")):
            ax.plot(x, np.cumsum(terms[base:, i])[:len(x)], lw=1.2, label=f"from {name}")
        ax.plot(x, np.cumsum(terms[base:].sum(1))[:len(x)], color="k", lw=1.5, label="eq. (31), total")
        ax.set_ylabel(f"cumulative update of K({'NZP'[j // 3]},{'NZP'[j % 3]})")
        ax.set_xlabel("episode")
        ax.legend(fontsize=7)
        for row in axes[:, col]:
            if sat is not None:
                row.axvline(start + 0.5, color="tab:orange", lw=1, ls="--")
                row.axvline(sat + 1, color="tab:red", lw=1, ls="--")
    fig.suptitle("QLFIS as printed, case 1: the actor's step (31) is the small difference of two large critic terms "
                 "(bottom); orange: first episode without capture, red: actions saturated", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--show", default=None, help="learners for the figure, e.g. 7,1 (default: the first "
                        "collapsed learner that saturated, and the first learner within 5 %% of classical)")
    parser.add_argument("--load", action="store_true", help="re-plot from <out>/diagnosis.npz")
    args, overrides = parser.parse_known_args()
    args.out.mkdir(parents=True, exist_ok=True)
    data = args.out / "diagnosis.npz"
    if args.load:
        rec = dict(np.load(data))
    else:
        rec = train(overrides)
        np.savez_compressed(data, **rec)
    text, collapsed = summary(rec)
    (args.out / "diagnosis.md").write_text(text + "\n")
    print(text)
    if args.show:
        show = [int(k) for k in args.show.split(",")]
    else:
        sick = [k for k in collapsed if onsets(rec, k)[1] is not None][:1]
        good = [k for k in range(rec["final_times"].shape[0])
                if (rec["final_times"][k] <= 1.05 * rec["classical"] + 1e-9).all()][:1]
        show = (sick + good) or [0]
    figure(rec, show, args.out / "collapse.png")


if __name__ == "__main__":
    main()
