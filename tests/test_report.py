"""The report of a sweep: every table and figure, numbers taken from the runs, definitions, missing pieces."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import compose

from fuzzytorch import paper, report
from fuzzytorch.report import (
    RunSummary,
    learner_ranking,
    mean_path_distance,
    median_learner,
    share_within_classical,
    smooth_records,
    write_report,
)
from fuzzytorch.training import load_trainer, run
from fuzzytorch.training.stats import format_times, median_with_misses

TINY = ["learners=2", "train.episodes=3", "game.max_steps=150", "eval.every=1", "train.progress=false"]
FIGURES = ["mfs_case1_qlfis_pursuer.png", "mfs_case3_qlfis_pursuer.png", "mfs_case3_qlfis_evader.png",
           "paths_case1_qlfis.png", "paths_case3_qlfis.png", "learning_curves_case1.png", "learning_curves_case3.png"]


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    """A sweep directory laid out like a Hydra multirun: case 1 QLFIS and classical, case 3 QLFIS (no case 2)."""
    root = tmp_path_factory.mktemp("sweep")
    for n, overrides in enumerate([["game=case1", "method=qlfis", *TINY], ["game=case1", "method=classical"],
                                   ["game=case3", "method=qlfis", *TINY]]):
        run(compose(overrides), root / str(n))
    return root


@pytest.fixture(scope="module")
def written(sweep, tmp_path_factory) -> Path:
    return write_report(sweep, tmp_path_factory.mktemp("report"))


def results(sweep: Path, n: int) -> dict:
    return json.loads((sweep / str(n) / "results.json").read_text())


def table_after(markdown: str, heading: str) -> list[list[str]]:
    """The body rows (cells) of the first Markdown table after the line ``heading``."""
    lines = markdown.splitlines()
    start = lines.index(heading)
    rows, seen = [], False
    for line in lines[start + 1:]:
        if line.startswith("|"):
            seen = True
            if not line.startswith("|---"):
                rows.append([c.strip() for c in line.strip("|").split("|")])
        elif seen:
            break
    return rows[1:]  # without the header


def row(rows: list[list[str]], *first: str) -> list[str]:
    matches = [r for r in rows if r[: len(first)] == list(first)]
    assert len(matches) == 1, (first, rows)
    return matches[0]


def test_report_writes_every_table_and_figure(written):
    text = written.read_text()
    headings = ["### Case 1 (Table II)", "### Case 2 (Table IV)", "## Learners within 5 % of classical",
                "## Learning time (Table VII, and Tables II and IV)",
                "### Case 1, QLFIS (proposed), pursuer (Table I)", "### Case 3, QLFIS (proposed), pursuer (Table V)",
                "### Case 3, QLFIS (proposed), evader (Table VI)", "## Case 3: both players learn",
                "## Learning curves", "## Definitions"]
    for heading in headings:
        assert heading in text.splitlines(), heading
    assert "_No case-2 runs in this sweep._" in text
    assert "case 2 / QLFIS (proposed) (`game=case2 method=qlfis`)" in text  # listed as missing
    for name in FIGURES:
        path = written.parent / name
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        assert f"]({name})" in text
    assert "the paper's Fig. 6" in text and "the paper's Fig. 13" in text


def test_capture_time_cells_come_from_results_json(sweep, written):
    text = written.read_text()
    table_ii = table_after(text, "### Case 1 (Table II)")
    classical = results(sweep, 1)["evaluation"]
    assert row(table_ii, "classical control strategy", "ours")[2:6] == [f"{r['capture_time_s'][0]:.1f}"
                                                                         for r in classical]
    table = paper.CAPTURE_TIMES[1]
    expected = [f"{v:.1f}" for v in table["classical"].values()]
    assert row(table_ii, "classical control strategy", "paper")[2:6] == expected == ["9.6", "10.4", "4.5", "8.5"]
    assert row(table_ii, "QLFIS (proposed)", "paper")[2:] == [*(f"{v:.1f}" for v in table["qlfis"].values()), "",
                                                              f"{paper.LEARNING_TIMES[1]['qlfis']:.1f}"]
    assert row(table_ii, "Dai et al. [19]", "paper")[-1] == f"{paper.LEARNING_TIMES[1]['dai']:.1f}" == "258.6"
    qlfis = results(sweep, 0)
    final = [r["capture_time_s"] for r in qlfis["evaluation"]
             if r["pursuer"] == "learned" and r["controller"] == "final"]
    misses = sum(v is None for values in final for v in values)
    assert row(table_ii, "QLFIS (proposed)", "ours, final")[6] == f"{misses}/8"
    assert row(table_ii, "QLFIS (proposed)", "ours, final")[7] == f"{qlfis['learning_time_s']:.1f} (L = 2)"

    # Case 3: the classical pursuer against the (barely trained) learned evader catches it from every start.
    case3 = results(sweep, 2)
    rows = [r for r in case3["evaluation"] if (r["pursuer"], r["evader"], r["controller"]) == ("classical", "learned",
                                                                                                 "best")]
    values = [r["capture_time_s"] for r in rows]
    assert all(v is not None for vs in values for v in vs)
    expected = [f"{np.median(v):.1f} [{min(v):.1f}–{max(v):.1f}]" for v in values]
    cells = row(table_after(text, "## Case 3: both players learn"), "QLFIS (proposed)", "classical P vs learned E",
                "best")
    assert cells[3:7] == expected

    table_vii = table_after(text, "## Learning time (Table VII, and Tables II and IV)")
    cells = row(table_vii, "case 3", "QLFIS (proposed)")
    assert cells[2:5] == ["1", "2", "3"]
    assert cells[5:7] == [f"{case3['learning_time_s']:.1f}", f"{case3['learning_time_s'] / 2:.2f}"]
    evaluations = torch.load(sweep / "2" / "last.pt", weights_only=True)["trainer"]["time"]["eval"]
    assert cells[7] == f"{evaluations:.1f}"
    assert cells[9:] == [f"{paper.LEARNING_TIMES[3]['qlfis']:.1f}", "Table VII"]
    assert row(table_vii, "case 2", "QLFIS (proposed)")[5] == "not in this sweep"


def test_decision_table_is_the_median_learners_best_controller(sweep, written):
    runs = report.collect(sweep)
    ref = median_learner(report.select(runs, 1, "qlfis"), "pursuer")
    assert ref is not None and ref.run.path == sweep / "0"
    best = load_trainer(sweep / "0" / "best.pt").agents["pursuer"].actor.decision_table(ref.index).values
    final = load_trainer(sweep / "0" / "last.pt").agents["pursuer"].actor.decision_table(ref.index).values
    rows = table_after(written.read_text(), "### Case 1, QLFIS (proposed), pursuer (Table I)")
    assert [r[0] for r in rows] == ["N", "Z", "P"]
    ours = np.array([[float(c) for c in r[1:7]] for r in rows])
    np.testing.assert_allclose(ours[:, :3], best.numpy(), atol=5e-5)
    np.testing.assert_allclose(ours[:, 3:], final.numpy(), atol=5e-5)
    assert rows[0][7:] == [f"{v:.4f}" for v in paper.DECISION_TABLES[1, "pursuer"][1][0]]  # the paper's Table I


def _run(times: dict[tuple[str, str], list[list[float | None]]], classical: list[float | None],
         diverged: tuple[int, ...] = ()) -> RunSummary:
    """A synthetic run with two evaluation starts: ``times[pairing]`` is ``[start][learner]``."""
    starts = [[1.0, 1.0], [2.0, 2.0]]
    rows = [{"evader_start": s, "pursuer": "classical", "evader": "classical", "controller": "final",
             "capture_time_s": [c]} for s, c in zip(starts, classical, strict=True)]
    for (pursuer, evader), per_start in times.items():
        rows += [{"evader_start": s, "pursuer": pursuer, "evader": evader, "controller": "best",
                  "capture_time_s": v} for s, v in zip(starts, per_start, strict=True)]
    learners = len(next(iter(times.values()))[0])
    return RunSummary(Path("."), "case3", 3, "qlfis", 0, learners, 10, 1.0, 100, rows,
                      [{"learner": k} for k in diverged])


def test_median_learner_ranks_misses_then_mean_time():
    # learner:                  0      1     2      3     4 (diverged)
    lc = [[12.0, 10.0, None, 11.0, None], [12.0, 10.0, 9.0, 11.0, None]]
    cl = [[5.0, 9.0, None, 7.0, None], [5.0, 9.0, 8.0, 7.0, None]]
    run_ = _run({("learned", "classical"): lc, ("classical", "learned"): cl}, [10.0, 10.0], diverged=(4,))
    assert [r.index for r in learner_ranking([run_], "pursuer")] == [1, 3, 0, 2]
    assert median_learner([run_], "pursuer").index == 3  # position (4 - 1) // 2 = 1
    assert [r.index for r in learner_ranking([run_], "evader")] == [2, 1, 3, 0]  # an escape is the evader's best
    assert median_learner([run_], "evader").index == 1


def test_share_within_five_percent_of_classical():
    lc = [[10.0, 10.5, 10.6, None], [8.0, 8.4, 8.0, 8.0]]
    cl = [[10.0, 9.5, 9.4, None], [8.0, 7.6, 8.0, 8.0]]
    run_ = _run({("learned", "classical"): lc, ("classical", "learned"): cl}, [10.0, 8.0])
    assert share_within_classical([run_], "pursuer", "best") == (2, 4)  # 10.6 > 10.5 and no capture fail
    assert share_within_classical([run_], "evader", "best") == (3, 4)  # 9.4 < 9.5 fails; an escape counts


def test_median_and_cell_format_count_games_without_capture():
    assert median_with_misses([4.0, 2.0, None]) == 4.0  # None ranks slowest
    assert median_with_misses([4.0, None]) is None
    assert format_times([9.6]) == "9.6"
    assert format_times([None]) == "no capture"
    assert format_times([4.0, 2.0, None]) == "4.0 [2.0–4.0], 1/3 ✗"
    assert format_times([4.0, None]) == "no capture (1/2 ✗; captures 4.0–4.0)"
    assert format_times([None, None]) == "no capture (2/2 ✗)"


def test_mean_path_distance_holds_the_final_position_of_the_shorter_game():
    learned = torch.tensor([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 0.0]])  # 2 steps, then held (batch padding)
    classical = torch.tensor([[0.0, 0.0], [0.0, 1.0], [0.0, 1.0], [0.0, 1.0]])  # 1 step
    # t = 0, 1, 2: distances 0, √2, √5
    assert mean_path_distance(learned, classical, 2, 1) == pytest.approx((0 + 2**0.5 + 5**0.5) / 3)
    assert mean_path_distance(classical, learned, 1, 2) == pytest.approx((0 + 2**0.5 + 5**0.5) / 3)


def test_learning_curves_from_the_per_learner_records(sweep):
    capture_step = np.array([[-1, 50, 30, -1], [40, -1, 20, -1]])
    lengths = np.array([[150, 50, 30, 150], [40, 150, 20, 0]])  # learner 1 did not play episode 4
    curves = smooth_records(capture_step, lengths, 0.1, window=2)
    np.testing.assert_allclose(curves.capture_rate, [[0.0, 0.5, 1.0, 0.5], [1.0, 0.5, 0.5, np.nan]])
    np.testing.assert_allclose(curves.capture_time, [[np.nan, 5.0, 4.0, 3.0], [4.0, 4.0, 2.0, np.nan]])

    trainer = load_trainer(sweep / "0" / "last.pt")
    from_checkpoint = report.learning_curves(report.collect(sweep / "0")[0])
    assert from_checkpoint.source == "checkpoint" and from_checkpoint.capture_rate.shape == (2, 3)
    np.testing.assert_array_equal(from_checkpoint.capture_rate, (trainer.capture_step >= 0).astype(float))


def test_tensorboard_curves_when_the_checkpoint_is_missing(sweep, tmp_path):
    shutil.copytree(sweep / "0", tmp_path / "0", ignore=shutil.ignore_patterns("*.pt"))
    curves = report.learning_curves(report.collect(tmp_path)[0])
    trainer = load_trainer(sweep / "0" / "last.pt")
    assert curves.source == "tensorboard" and curves.capture_rate.shape == (1, 3)
    np.testing.assert_allclose(curves.capture_rate[0], (trainer.capture_step >= 0).mean(0), atol=1e-6)


def test_a_partial_sweep_is_reported_with_what_is_missing(sweep, tmp_path):
    shutil.copytree(sweep / "1", tmp_path / "sweep" / "classical")  # only the classical case-1 run
    (tmp_path / "sweep" / "broken").mkdir()
    (tmp_path / "sweep" / "broken" / "results.json").write_text("{not json")
    assert report.main([str(tmp_path / "sweep"), "--out", str(tmp_path / "out")]) == 0
    text = (tmp_path / "out" / "report.md").read_text()
    assert "_No case-2 runs in this sweep._" in text and "_No case-3 runs in this sweep._" in text
    assert "_No fuzzy controllers with checkpoints in this sweep._" in text
    assert "broken/results.json: unreadable results" in text
    assert row(table_after(text, "### Case 1 (Table II)"), "QLFIS (proposed)", "ours")[2] == "not in this sweep"
    assert not list((tmp_path / "out").glob("*.png"))


def test_runs_that_did_not_finish_are_listed_and_never_pooled(sweep, tmp_path):
    partial = tmp_path / "sweep"
    shutil.copytree(sweep / "0", partial / "finished")
    shutil.copytree(sweep / "1", partial / "classical")
    run(compose(["game=case1", "method=qlfis", *TINY, "train.stop_after=1", "seed=5"]), partial / "paused")
    text = write_report(partial, tmp_path / "out").read_text()
    assert "2 finished run(s) (1 left out, not finished)" in text
    assert "`paused` (paused after 1 of 3 episodes)" in text.split("**Left out of every table and figure**")[1]
    runs_table = table_after(text, "## Runs")
    assert row(runs_table, "`paused`")[6] == "paused after 1 of 3 episodes"
    assert row(runs_table, "`finished`")[6] == "finished"
    final = row(table_after(text, "### Case 1 (Table II)"), "QLFIS (proposed)", "ours, final")
    assert final[6].endswith("/8") and final[7].endswith("(L = 2)")  # the finished run's 2 learners only
    runs = report.collect(partial)
    with pytest.raises(ValueError, match=r"only finished runs can be pooled; not finished: .*paused \(paused after 1"):
        report.pooled(runs, ("learned", "classical"), "final")


def test_a_run_without_periodic_evaluation_is_reported_with_its_final_controller(tmp_path):
    run(compose(["game=case1", "method=qlfis", *TINY, "eval.every=0"]), tmp_path / "sweep" / "0")
    text = write_report(tmp_path / "sweep", tmp_path / "out").read_text()
    final = row(table_after(text, "### Case 1 (Table II)"), "QLFIS (proposed)", "ours, final")
    assert final[6].endswith("/8")
    assert not [r for r in table_after(text, "### Case 1 (Table II)") if r[1] == "ours, best"]
    assert "The run kept no best controller (`eval.every=0`): its final one is shown." in text
    rows = table_after(text, "### Case 1, QLFIS (proposed), pursuer (Table I)")
    header = text.split("### Case 1, QLFIS (proposed), pursuer (Table I)")[1].split("\n| ")[1]
    assert "N (final)" in header and "(best)" not in header
    values = load_trainer(tmp_path / "sweep" / "0" / "last.pt").agents["pursuer"].actor
    ref = median_learner(report.collect(tmp_path / "sweep"), "pursuer", "final")
    np.testing.assert_allclose(np.array([[float(c) for c in r[1:4]] for r in rows]),
                               values.decision_table(ref.index).values.numpy(), atol=5e-5)
    assert "no `best.pt`" not in text  # not a problem: there is none to read
    assert (tmp_path / "out" / "mfs_case1_qlfis_pursuer.png").exists()
    assert "final controllers (the run kept no best ones)" in text


# ---------------------------------------------------------------------------------------------- learning speed
def test_within_classical_counts_every_start_and_ignores_starts_the_classical_pair_misses():
    from fuzzytorch.report.statistics import within_classical

    nan = float("nan")
    times = np.array([[10.0, 5.0, nan], [10.6, 5.0, 3.0], [10.4, nan, 3.0]])
    classical = [10.0, 5.0, None]  # the classical pair misses at the third start: no condition there
    assert within_classical(times, classical, "pursuer").tolist() == [True, False, False]
    # a learned evader counts if the classical pursuer needs at least 95 % of the time, or never catches it
    assert within_classical(np.array([[9.4, 5.0, 1.0], [9.6, nan, 1.0]]), classical, "evader").tolist() == [
        False, True]


def test_learning_speed_from_a_hand_made_evaluation_history(tmp_path):
    """Shares per round, and each learner's first round within 5 %, its steps and wall time then."""
    import dataclasses

    from fuzzytorch.report.statistics import _selection_classical, learning_speed
    from fuzzytorch.training.checkpoint import FORMAT, VERSION, save_checkpoint
    from fuzzytorch.training.config import Config

    payload = {"format": FORMAT, "version": VERSION, "kind": "last", "config": dataclasses.asdict(Config())}
    classical = np.array(_selection_classical(payload), dtype=float)
    assert len(classical) == 16 and np.isfinite(classical).all()
    slow, good, never = classical * 1.2, classical * 1.01, np.full(16, np.nan)
    history = [  # learner 0 gets there in round 2, learner 1 in round 1, learner 2 never; learner 2 frozen later
        {"episode": 25, "learning_time_s": 3.0, "steps": [400, 500, 450], "pursuer": [0, 0, 0],
         "pursuer_times": [slow.tolist(), good.tolist(), never.tolist()]},
        {"episode": 50, "learning_time_s": 7.0, "steps": [800, 900, -1], "pursuer": [0, 0, 0],
         "pursuer_times": [good.tolist(), slow.tolist(), never.tolist()]},
    ]
    payload["trainer"] = {"eval_history": history}
    save_checkpoint(tmp_path / "last.pt", payload)
    summary = RunSummary(path=tmp_path, game="case1", case=1, method="qlfis", seed=0, learners=3, episodes=50,
                         learning_time_s=7.0, steps=0, evaluation=[], diverged=[], status="finished")
    speed = learning_speed([summary], "pursuer")
    np.testing.assert_array_equal(speed.episodes, [25, 50])
    np.testing.assert_allclose(speed.share, [1 / 3, 1 / 2])  # round 2: learner 2 was not evaluated
    np.testing.assert_array_equal(speed.first_episode, [50, 25, np.nan])
    np.testing.assert_array_equal(speed.first_steps, [800, 500, np.nan])
    np.testing.assert_array_equal(speed.first_seconds, [7.0, 3.0, np.nan])
    assert speed.learners == 3


def test_the_report_shows_the_learning_speed_of_each_method(sweep, written):
    text = written.read_text()
    assert "## Learning speed" in text and "### Case 1, learned pursuer" in text
    assert (written.parent / "learning_speed_case1_pursuer.png").read_bytes()[:4] == b"\x89PNG"
    rows = table_after(text, "### Case 1, learned pursuer")
    cells = row(rows, "QLFIS (proposed)")
    assert cells[1] == "2"  # learners
    state = torch.load(sweep / "0" / "last.pt", weights_only=True)["trainer"]
    assert len(state["eval_history"]) == 3 and len(state["eval_history"][0]["pursuer_times"][0]) == 16
