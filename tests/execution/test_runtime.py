"""Clocks and scan-clock timers: virtual time never sleeps, accelerated time runs X times faster.

Nothing here times the machine: the clocks are checked against a fake monotonic time, and the
scan loop's real-clock path against a scripted clock that stalls where the test says (a loaded
machine only adds stalls; the figures of a real clock are `cellctl bench`'s).
"""

from __future__ import annotations

import pytest

from cellctl.runtime.scan import clock as clock_mod
from cellctl.runtime.scan.clock import AcceleratedClock, VirtualClock
from cellctl.runtime.scan.timers import ScanTimers
from cellctl.runtime.sim.simulate import fixed_planner, simulate


class FakeTime:
    """time.monotonic / time.sleep of a machine whose sleeps end `oversleep` s late; each
    reading of the clock takes 10 µs (so a spin ends)."""

    def __init__(self, oversleep: float = 0.0) -> None:
        self.t = 1000.0
        self.oversleep = oversleep
        self.sleeps: list[float] = []

    def monotonic(self) -> float:
        self.t += 1e-5
        return self.t

    def sleep(self, s: float) -> None:
        assert s >= 0
        self.sleeps.append(s)
        self.t += s + self.oversleep


@pytest.fixture
def fake_time(monkeypatch: pytest.MonkeyPatch) -> FakeTime:
    fake = FakeTime()
    monkeypatch.setattr(clock_mod.time, "monotonic", fake.monotonic)
    monkeypatch.setattr(clock_mod.time, "sleep", fake.sleep)
    return fake


def test_virtual_clock_jumps(fake_time: FakeTime):
    c = VirtualClock()
    c.sleep_until(3600.0)
    assert c.now() == 3600.0 and fake_time.sleeps == [] and fake_time.t == 1000.0  # untouched
    c.sleep_until(10.0)  # never backwards
    assert c.now() == 3600.0


def test_accelerated_clock_scales_real_time(fake_time: FakeTime):
    c = AcceleratedClock(speed=100.0)
    c.sleep_until(5.0)  # 5 cell seconds = 50 ms real: slept, then spun out the last few ms
    assert 0.045 <= sum(fake_time.sleeps) < 0.05  # most of it slept, never past the deadline
    assert 5.0 <= c.now() <= 5.0 + 0.01  # ended within a few 10 µs clock readings (x100)
    fake_time.t += 0.02  # 20 ms real later: 2 cell seconds
    assert c.now() == pytest.approx(7.0, abs=0.01)
    before = list(fake_time.sleeps)
    c.sleep_until(6.0)  # passed: returns at once
    assert fake_time.sleeps == before
    resumed = AcceleratedClock(speed=2.0, start=30.0)  # a resumed shift goes on from 30 s
    assert resumed.now() == pytest.approx(30.0, abs=1e-3)
    with pytest.raises(ValueError):
        AcceleratedClock(0)


def test_a_late_wake_up_is_never_early(fake_time: FakeTime):
    fake_time.oversleep = 0.004  # every sleep wakes 4 ms late (a busy core)
    c = AcceleratedClock(speed=10.0)
    for t in (0.5, 1.0, 1.01, 3.0):
        c.sleep_until(t)
        assert c.now() >= t - 1e-12


def test_timers_pause_and_resume():
    t = ScanTimers()
    t.arm("x", 0.0, 10.0)
    assert not t.expired("x", 9.99)
    t.pause("x", 4.0)  # 6 s left
    assert not t.expired("x", 100.0) and t.next_deadline() is None
    t.resume("x", 100.0)
    assert t.next_deadline() == pytest.approx(106.0)
    assert not t.expired("x", 105.9)
    assert t.expired("x", 106.0)
    assert not t.expired("x", 107.0)  # fires once
    assert not t.armed("x")


class StallingClock:
    """A real-time clock as the scan loop sees it (not virtual: it scans every period, counts
    overruns) whose time is scripted: at each cell time in `stalls` the machine stops for that
    many cell seconds, as a busy core would; otherwise every deadline is met exactly."""

    virtual = False

    def __init__(self, stalls: dict[float, float] | None = None) -> None:
        self._t = 0.0
        self._stalls = sorted((stalls or {}).items())
        self.stalled = 0.0

    def now(self) -> float:
        return self._t

    def sleep_until(self, t: float) -> None:
        self._t = max(self._t, t)
        while self._stalls and self._stalls[0][0] <= self._t:
            self._t += self._stalls.pop(0)[1]


def _j2_slow_t5(paper_cell, plan_of, scenario_of):
    j2 = plan_of(paper_cell, "J2", [["T3"], ["T1", "T2"]], [["T4"], ["T5", "T6"]])
    return j2, scenario_of({"human": {"durations": {"T5": 15.0}}})


def _order(job: dict) -> list[tuple[str, str, int]]:
    return [(e["task"], e["agent"], e["level"]) for e in job["timeline"]]


def test_the_real_clock_path_on_time_gives_the_virtual_shift(paper_cell, paper_j1, plan_of,
                                                             scenario_of):
    """Scanning every period on a clock that is never late is the virtual shift, exactly:
    skipping the idle scans (virtual time) changes nothing the charts see."""
    j2, sc = _j2_slow_t5(paper_cell, plan_of, scenario_of)
    plans = {"J1": paper_j1, "J2": j2}
    virtual = simulate(paper_cell, sc, planner=fixed_planner(dict(plans)))
    on_time = simulate(paper_cell, sc, planner=fixed_planner(dict(plans)),
                       clock=StallingClock())
    assert virtual.result["jobs"] == on_time.result["jobs"]
    assert on_time.stats.overruns == 0 and on_time.stats.skipped == 0
    assert virtual.stats.skipped > 0 and virtual.stats.scans < on_time.stats.scans


def test_a_stalled_scan_only_delays_what_follows_it(paper_cell, paper_j1, plan_of, scenario_of):
    """Two stalls of 0.8 cell s in J1, each counted as an overrun. Worked by hand from the
    virtual shift (human T7 0-25, T8 25-50, T5 50-65, T9 65-90; robot T3 0-12, T4 12-24,
    T6 24-49, ...): the stall at 12 s, when the robot's T3 ends, moves the robot's chain to
    49.8 s, still before the human's T8 ends: no effect on J1's 90 s. The stall at 25 s, when
    the human's T7 ends, moves the human's whole chain, the critical one: J1 90.8 s. J2 after
    it is the same 65 s; the order of the work does not change."""
    j2, sc = _j2_slow_t5(paper_cell, plan_of, scenario_of)
    plans = {"J1": paper_j1, "J2": j2}
    virtual = simulate(paper_cell, sc, planner=fixed_planner(dict(plans)))
    assert [j["makespan"] for j in virtual.result["jobs"]] == [90.0, 65.0]
    clock = StallingClock({12.0: 0.8, 25.0: 0.8})
    stalled = simulate(paper_cell, sc, planner=fixed_planner(dict(plans)), clock=clock)
    assert stalled.ok and stalled.stats.overruns == 2
    assert [j["makespan"] for j in stalled.result["jobs"]] == [pytest.approx(90.8),
                                                                 pytest.approx(65.0)]
    for a, b in zip(virtual.result["jobs"], stalled.result["jobs"], strict=True):
        assert _order(a) == _order(b)
    robot = {e["task"]: e for e in stalled.result["jobs"][0]["timeline"] if e["agent"] == "robot"}
    assert robot["T4"]["start"] == pytest.approx(12.8) and robot["T6"]["end"] < 50.8


def test_accelerated_run_keeps_the_plans_order(paper_cell, paper_j1, plan_of, scenario_of):
    """The same charts on the accelerated real clock (x100: the shift in ~1.5 s). How late
    the machine wakes is not asserted (bench measures it); level by level each agent does
    its plan's tasks in order, whatever the delays, and no job is shorter than in virtual
    time (a late scan can only delay)."""
    j2, sc = _j2_slow_t5(paper_cell, plan_of, scenario_of)
    plans = {"J1": paper_j1, "J2": j2}
    virtual = simulate(paper_cell, sc, planner=fixed_planner(dict(plans)), reschedule=False)
    fast = simulate(paper_cell, sc, planner=fixed_planner(dict(plans)), reschedule=False,
                    clock=AcceleratedClock(100.0))
    assert fast.ok, fast.result["shift"].get("fault")
    for a, b in zip(virtual.result["jobs"], fast.result["jobs"], strict=True):
        for agent in ("human", "robot"):
            assert [x for x in _order(a) if x[1] == agent] == \
                [x for x in _order(b) if x[1] == agent]
        assert b["makespan"] >= a["makespan"] - 1e-6


def test_a_wake_cuts_the_real_clocks_sleep_short_and_is_cleared() -> None:
    """`sleep_until_woken`: a wake set by another thread ends the sleep before its deadline
    (True, the wake cleared); with no wake it returns at the deadline (False). The deadline is
    30 s away so that only the wake can have ended the first sleep (no timing asserted)."""
    import threading

    from cellctl.runtime.scan.clock import WakeableClock

    c = AcceleratedClock(1.0)
    assert isinstance(c, WakeableClock) and not isinstance(VirtualClock(), WakeableClock)
    wake = threading.Event()
    threading.Timer(0.05, wake.set).start()
    assert c.sleep_until_woken(c.now() + 30.0, wake) is True
    assert not wake.is_set() and c.now() < 30.0
    t = c.now() + 0.02
    assert c.sleep_until_woken(t, wake) is False and c.now() >= t
    wake.set()
    assert c.sleep_until_woken(c.now() - 1.0, wake) is False  # passed already: not early
