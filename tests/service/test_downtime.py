"""Downtime after a restart on the right clock (issue 20, DESIGN §8): on the same boot the
boot clock (an NTP step of the wall clock between crash and restart does not count), after a
reboot the wall clock, capped and marked. Hand-worked cases."""

from __future__ import annotations

from types import SimpleNamespace

from cellctl.runtime.service.downtime import WALL_CAP_S, downtime


def _journal(boot_id: str | None, last_boot: float | None, last_wall: float):
    return SimpleNamespace(boot_id=boot_id, last_boot=last_boot, last_wall=last_wall)


def test_same_boot_uses_the_boot_clock_whatever_the_wall_clock_did() -> None:
    # crashed at boot clock 1000 s; restarted 12 s later; NTP stepped the wall clock 1 h ahead
    d = downtime(_journal("b1", 1000.0, 5_000.0), now_wall=5_000.0 + 12 + 3600,
                 now_boot=1012.0, this_boot="b1")
    assert (d.seconds, d.clock, d.capped) == (12.0, "boot", False)


def test_after_a_reboot_the_wall_clock_capped() -> None:
    d = downtime(_journal("b1", 1000.0, 5_000.0), now_wall=5_030.0, now_boot=3.0,
                 this_boot="b2")
    assert (d.seconds, d.clock, d.capped) == (30.0, "wall", False)
    d = downtime(_journal("b1", 1000.0, 5_000.0), now_wall=5_000.0 + 86_400,
                 now_boot=3.0, this_boot="b2")
    assert (d.seconds, d.clock, d.capped) == (WALL_CAP_S, "wall", True)
    d = downtime(_journal("b1", 1000.0, 5_000.0), now_wall=4_000.0, now_boot=3.0,
                 this_boot="b2")  # the wall clock went back across the reboot
    assert (d.seconds, d.clock, d.capped) == (0.0, "wall", True)


def test_a_journal_without_boot_stamps_falls_back_to_the_wall_clock() -> None:
    d = downtime(_journal(None, None, 100.0), now_wall=107.5, now_boot=50.0, this_boot="b1")
    assert (d.seconds, d.clock) == (7.5, "wall")
