"""TensorBoard logging of a training run: grouped scalars (CleanRL style), histograms, figures, text."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from fuzzytorch.training.loop import Trainer


def _nanmedian(values: np.ndarray) -> float | None:
    values = values[np.isfinite(values)]
    if values.size <= 1:  # (one learner: its value; np.median's own Python was a tenth of a run's logging)
        return float(values[0]) if values.size else None
    return float(np.median(values))


class TensorBoardLogger:
    """Called by the trainer each time every learner has finished an episode, and after each evaluation.

    Scalars are medians over learners (``charts/…``, ``losses/…``, ``eval/…``); with few learners each learner
    also gets its own curve under ``per_learner/…``.
    """

    def __init__(self, log_dir, trainer: Trainer) -> None:
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(str(log_dir))
        self.per_learner = trainer.L <= trainer.cfg.log.per_learner_max
        self.histograms_every = trainer.cfg.log.histograms_every
        self.started = time.perf_counter()
        self.initial_figures_done = False

    def __call__(self, trainer: Trainer, episode: int) -> None:
        w = self.writer
        stats = trainer.episode_stats(episode)
        alive = ~trainer.frozen.cpu().numpy()
        capture_time = stats["capture_time"][alive]
        median = _nanmedian(capture_time)
        if median is not None:
            w.add_scalar("charts/capture_time", median, episode)
        w.add_scalar("charts/capture_rate", float(np.nanmean(stats["captured"][alive])) if alive.any() else 0.0,
                     episode)
        for tag, key in (("charts/episodic_return", "return"), ("losses/td_error", "td_error"),
                         *((f"charts/{key.replace('/', '_')}_share", key) for key in stats if "/" in key)):
            value = _nanmedian(stats[key][alive])
            if value is not None:
                w.add_scalar(tag, value, episode)
        w.add_scalar("charts/SPS", trainer.total_steps() / max(trainer.learning_time, 1e-9), episode)
        w.add_scalar("charts/diverged", float(trainer.frozen.sum()), episode)
        if self.per_learner:
            for k in range(trainer.L):
                if np.isfinite(stats["capture_time"][k]):
                    w.add_scalar(f"per_learner/capture_time/learner_{k}", stats["capture_time"][k], episode)
                w.add_scalar(f"per_learner/episodic_return/learner_{k}", stats["return"][k], episode)
        self._watched(trainer, episode, stats)
        if not self.initial_figures_done:
            self._figures(trainer, 0)
            self.initial_figures_done = True
        if episode % self.histograms_every == 0:
            self._histograms(trainer, episode)

    def _watched(self, trainer: Trainer, episode: int, stats: dict[str, np.ndarray]) -> None:
        """The learners of ``log.learners``, each under ``learner_<k>/``: capture time, return, TD error, the
        agents' per-episode statistics (``<role>/clipped_share``) and every controller parameter at the end of the
        episode (``<role>/consequents/<δ set>_<δ̇ set>``, ``<role>/centers/<input>_<set>``, ``…/sigmas/…``)."""
        w = self.writer
        for i, k in enumerate(trainer.watched):
            prefix = f"learner_{k}"
            if np.isfinite(stats["capture_time"][k]):
                w.add_scalar(f"{prefix}/charts/capture_time", stats["capture_time"][k], episode)
            w.add_scalar(f"{prefix}/charts/episodic_return", stats["return"][k], episode)
            w.add_scalar(f"{prefix}/losses/td_error", stats["td_error"][k], episode)
            for key, values in stats.items():
                if "/" in key and np.isfinite(values[k]):
                    w.add_scalar(f"{prefix}/{key}_share", values[k], episode)
            for role in trainer.learning:
                labels = _parameter_labels(trainer.agents[role])
                for name, table in trainer.watched_controllers[role].items():
                    values = table[i, episode - 1].reshape(-1)
                    short = name.split(".")[-1]
                    for j, value in enumerate(values):
                        label = labels.get(short, [])
                        tag = label[j] if j < len(label) else str(j)
                        w.add_scalar(f"{prefix}/{role}/{short}/{tag}", value, episode)

    def on_evaluation(self, trainer: Trainer, record: dict) -> None:
        for role in trainer.learning:
            if f"{role}_returns" in record:  # a game scored by its return: the score is minus the mean return
                value = _nanmedian(-np.asarray(record[role], dtype=float))
                if value is not None:
                    self.writer.add_scalar("eval/episodic_return", value, record["episode"])
                continue
            scores = np.abs(np.asarray(record[role], dtype=float))
            tag = "eval/capture_time" if role == "pursuer" else "eval/evader_capture_time"
            value = _nanmedian(scores)
            if value is not None:
                self.writer.add_scalar(tag, value, record["episode"])

    def on_divergence(self, trainer: Trainer, divergence) -> None:
        self.writer.add_text("diverged", f"learner {divergence.learner}, episode {divergence.episode}, "
                             f"{divergence.role}: {', '.join(divergence.parameters)}", divergence.episode)
        self.writer.add_scalar("charts/diverged", float(trainer.frozen.sum()), divergence.episode)

    def _histograms(self, trainer: Trainer, episode: int) -> None:
        for role in trainer.learning:
            actor = getattr(trainer.agents[role], "actor", None)
            if actor is None:
                continue
            for name, p in actor.named_parameters():
                self.writer.add_histogram(f"params/{role}/{name}", p.detach().cpu(), episode)

    def _figures(self, trainer: Trainer, episode: int) -> None:
        import matplotlib

        matplotlib.use("Agg", force=False)
        from fuzzytorch.plotting import plot_memberships

        for role in trainer.learning:
            actor = getattr(trainer.agents[role], "actor", None)
            if actor is not None:
                self.writer.add_figure(f"memberships/{role}", plot_memberships(actor, 0), episode)

    def finish(self, trainer: Trainer, results: dict) -> None:
        """At the end: membership figures, histograms, decision tables, hyper-parameters with the final metrics."""
        import dataclasses

        episode = trainer.logged_upto
        self._figures(trainer, episode)
        self._histograms(trainer, episode)
        for role in trainer.learning:
            actor = getattr(trainer.agents[role], "actor", None)
            if actor is not None:
                self.writer.add_text(f"decision_table/{role}", actor.decision_table(0).to_markdown(), episode)
        metrics = {}
        for row in results["evaluation"]:
            values = [v for v in row["capture_time_s"] if v is not None]
            if values:
                x, y = row["evader_start"]
                key = f"hparam/{row['controller']}_{row['pursuer']}_vs_{row['evader']}_{x:g}_{y:g}"
                metrics[key] = float(np.median(values))
        for controller in ("final", "best"):  # a game scored by Gymnasium's returns
            values = [v for v in results.get(f"{controller}_returns") or [] if v is not None]
            if values:
                metrics[f"hparam/{controller}_return"] = float(np.median(values))
        cfg = trainer.cfg
        hparams = {"game": cfg.game.name, "method": cfg.method.name, "learners": cfg.learners, "seed": cfg.seed,
                   "episodes": cfg.train.episodes}
        for key, value in dataclasses.asdict(cfg.method).items():
            if isinstance(value, int | float | str | bool):
                hparams[f"method.{key}"] = value
        self.writer.add_hparams(hparams, metrics or {"hparam/steps": float(results["steps"])}, run_name=".")

    def close(self) -> None:
        self.writer.flush()
        self.writer.close()


def _parameter_labels(agent) -> dict[str, list[str]]:
    """Names for the flattened entries of a fuzzy actor's parameters: ``N_Z`` for the rule "δ is N AND δ̇ is Z",
    ``delta_N`` for a set; empty for an agent without a fuzzy actor (the entries are then numbered)."""
    import itertools

    actor = getattr(agent, "actor", None)
    if actor is None or not hasattr(actor, "decision_table"):
        return {}
    table = actor.decision_table(0)
    rules = ["_".join(c) for c in itertools.product(*table.mf_labels)]
    sets = [f"{name}_{label}" for name, labels in zip(table.input_names, table.mf_labels, strict=True)
            for label in labels]
    return {"consequents": rules, "centers": sets, "sigmas": sets}
