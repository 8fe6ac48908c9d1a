"""`cellctl sim` with `[monitoring] method = "oedtw"`: the scheduler's t_res comes from OE-DTW.

The paper's cell with OE-DTW monitoring and templates written by `cellctl references`; the
human's T5 (nominal 10 s) takes 15 s. The simulated human moves its wrists through every task
(the motion model of sim_bus) and the real OEDTWMonitor follows them in virtual time.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from cellctl.cli import cli
from cellctl.core.cellfile import load_cell
from cellctl.core.monitoring.monitor import ProgressMonitor
from cellctl.core.scenario import load_scenario
from cellctl.runtime.sim.simulate import simulate
from cellctl.runtime.sim.wrist import WristMonitor

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
SLOW = """
seed = 3
[human.durations]
T5 = 15.0
[plans.J1]
human = [["T7", "T8", "T5"], ["T9"]]
robot = [["T3", "T4", "T6"], ["T1", "T2"]]
"""


def oedtw_cell(tmp: Path, references: bool = True) -> Path:
    text = (EXAMPLES / "paper_cell.toml").read_text(encoding="utf-8")
    assert 'method = "elapsed"' in text
    path = tmp / "cell.toml"
    path.write_text(text.replace('method = "elapsed"',
                                 'method = "oedtw"\nreferences = "refs"'), encoding="utf-8")
    if references:
        res = CliRunner().invoke(cli, ["references", str(path)])
        assert res.exit_code == 0, res.output
        assert len(list((tmp / "refs").glob("*.npy"))) == 9
    return path


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("oedtw")
    scenario = tmp / "slow.toml"
    scenario.write_text(SLOW, encoding="utf-8")
    return oedtw_cell(tmp), scenario


def test_sim_json_keeps_every_invariant(setup: tuple[Path, Path]) -> None:
    cell_path, scenario = setup
    res = CliRunner().invoke(cli, ["sim", str(cell_path), "--scenario", str(scenario),
                                   "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    cell = load_cell(cell_path)
    for job in out["jobs"]:
        tasks = cell.jobs[job["job"]].tasks
        done = [e for e in job["timeline"] if e["outcome"] == "done"]
        assert sorted(e["task"] for e in done) == sorted(tasks)  # each task done once
        when = {e["task"]: e for e in done}
        for t in tasks:
            for p in cell.tasks[t].after:
                if p in when:
                    assert when[p]["end"] <= when[t]["start"] + 1e-9, (job["job"], p, t)
        for agent in ("human", "robot"):  # one task at a time per agent
            own = sorted((e["start"], e["end"]) for e in job["timeline"] if e["agent"] == agent)
            assert all(a[1] <= b[0] + 1e-9 for a, b in zip(own, own[1:], strict=False))
    (t5,) = [e for e in out["jobs"][0]["timeline"] if e["task"] == "T5"]
    assert t5["agent"] == "human" and t5["end"] - t5["start"] == pytest.approx(15.0)


def test_the_oedtw_monitor_answers_and_is_near_the_truth(setup: tuple[Path, Path]) -> None:
    cell_path, scenario = setup
    cell = load_cell(cell_path)
    run = simulate(cell, load_scenario(scenario, cell))
    assert run.ok
    mon = run.monitor
    assert isinstance(mon, WristMonitor)
    assert mon.monitor.tasks == {"T1", "T2", "T3", "T4", "T5", "T6", "T7", "T8", "T9"}
    t5 = [e for e in mon.trace if e.task == "T5" and 1.5 <= e.elapsed <= 13.0]
    assert len(t5) > 100  # asked on every scan while the robot waits
    assert all(e.progress is not None for e in t5)  # OE-DTW answered, not the fallback
    elapsed = np.array([e.elapsed for e in t5])
    est = np.array([e.remaining for e in t5])
    truth = 15.0 - elapsed  # T5 really lasts 15 s
    fallback = np.maximum(0.0, 10.0 - elapsed)  # what nominal time alone would say
    err = np.abs(est - truth).mean()
    assert np.abs(est - fallback).mean() > 2.0  # not the nominal answer
    assert err < 1.5 < np.abs(fallback - truth).mean()
    # the progress is the frames' progress, not elapsed / nominal
    prog = np.array([e.progress for e in t5])
    assert np.abs(prog - elapsed / 15.0).mean() < 0.06
    assert np.abs(prog - elapsed / 10.0).mean() > 0.15


def test_without_templates_or_with_elapsed_the_true_progress_stands_in(
        tmp_path: Path) -> None:
    no_refs = load_cell(oedtw_cell(tmp_path, references=False))
    assert isinstance(simulate(no_refs).monitor, ProgressMonitor)
    paper = load_cell(EXAMPLES / "paper_cell.toml")
    assert paper.monitoring.method == "elapsed"
    assert isinstance(simulate(paper).monitor, ProgressMonitor)
