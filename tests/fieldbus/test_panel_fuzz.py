"""Fuzz: arbitrary frames at the panel driver over python-can's virtual bus.

Nothing may escape the driver's threads, every frame is counted, and every standard data frame
on the button id as long as its mapping (5 bytes) gets exactly one reply — whatever its
content; a shorter one is ignored (DESIGN §7.2).
"""

from __future__ import annotations

import time
import uuid
from collections.abc import Callable

import can
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drivers.panel import ButtonPress
from drivers.panel_can import CanPanel
from drivers.panel_codec import ReplyResult

PANEL_IDS = [0x000, 0x095, 0x195, 0x215, 0x315, 0x415, 0x595, 0x701, 0x715, 0x196, 0x714]

frames = st.lists(
    st.tuples(
        st.one_of(st.sampled_from(PANEL_IDS), st.integers(0, 0x7FF)),
        st.binary(min_size=0, max_size=8),
        st.booleans(),  # extended id
        st.booleans(),  # remote frame
    ),
    min_size=1, max_size=40,
)


def wait_until(cond: Callable[[], bool], timeout: float = 30.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.005)
    return cond()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(batch=frames)
def test_arbitrary_frames_never_escape_and_are_counted(batch: list[tuple[int, bytes, bool,
                                                                          bool]]) -> None:
    channel = f"fuzz-{uuid.uuid4().hex}"
    driver = CanPanel(lambda: can.Bus(interface="virtual", channel=channel), (1, 2, 3, 40),
                         heartbeat_timeout_s=1e6, sdo_setup=False)
    peer = can.Bus(interface="virtual", channel=channel)
    try:
        driver.start()
        assert wait_until(lambda: driver.counters["opens"] == 1)
        # an operational panel (replies are PDOs: only to an operational node)
        peer.send(can.Message(arbitration_id=0x715, data=b"\x05", is_extended_id=False))
        assert wait_until(lambda: driver.online)
        while peer.recv(0.05) is not None:
            pass
        expect_replies = 0
        for arb, data, ext, remote in batch:
            msg = can.Message(arbitration_id=arb, data=b"" if remote else data,
                              dlc=len(data), is_extended_id=ext, is_remote_frame=remote)
            peer.send(msg)
            if arb == 0x195 and not ext and not remote and len(data) >= 5:
                expect_replies += 1
        assert wait_until(lambda: driver.counters["frames"] == len(batch) + 1)
        replies = 0
        deadline = time.monotonic() + 30  # a hang guard
        while time.monotonic() < deadline and replies < expect_replies:
            for e in driver.poll():
                if isinstance(e, ButtonPress):
                    driver.answer(e, ReplyResult.ACCEPTED)
            m = peer.recv(0.005)
            replies += m is not None and m.arbitration_id == 0x415
        while (m := peer.recv(0.05)) is not None:  # and no extra reply after them
            replies += m.arbitration_id == 0x415
        assert replies == expect_replies
        assert driver.counters["internal_errors"] == 0
    finally:
        driver.close()
        peer.shutdown()
