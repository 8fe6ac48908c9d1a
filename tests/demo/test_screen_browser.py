"""The operator screen in a real headless browser (Debian's chromium through selenium and
chromium's driver), DESIGN §8, §12 "Operator screen": the page follows a shift of `cellctl
run` over the simulated buses, a touch DONE is accepted and journaled as a screen press, it
fits 1280×800 with no scrolling, and bound to another address than 127.0.0.1 input without
the token is refused (with no token file at all the page is view-only)."""

from __future__ import annotations

import json
import shutil
import socket
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "service"))
from cellrun import EXAMPLES, check_shift, finish, report, start_run  # noqa: E402
from wired import wired_cell_file  # noqa: E402

from cellctl.runtime.faces.screen import ScreenServer  # noqa: E402
from cellctl.runtime.faces.screen_state import ScreenState  # noqa: E402
from cellctl.runtime.service.journal import read_journal  # noqa: E402
from cellctl.runtime.sim.buscell import simulators  # noqa: E402
from tests.demo.browser import chromium  # noqa: E402

SPEED = 20.0
pytestmark = [pytest.mark.timeout(400),
              pytest.mark.skipif(chromium() is None or shutil.which("chromedriver") is None,
                                 reason="Debian's chromium and chromium-driver are needed "
                                        "(.ci/run installs them)")]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture()
def browser():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = chromium() or ""
    for a in ("--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
              "--window-size=1280,800", "--disable-dev-shm-usage"):
        opts.add_argument(a)
    d = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=opts)
    d.execute_cdp_cmd("Emulation.setDeviceMetricsOverride",  # the cell PC's 1280×800 monitor
                      {"width": 1280, "height": 800, "deviceScaleFactor": 1, "mobile": False})
    yield d
    d.quit()


def wait_http(url: str, timeout: float = 30.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            urllib.request.urlopen(url, timeout=1).read()
            return
        except OSError:
            time.sleep(0.05)
    raise AssertionError(f"{url} never answered")


def test_the_screen_follows_a_shift_and_takes_a_touch_done(tmp_path: Path, browser) -> None:
    port = free_port()
    with simulators(EXAMPLES / "paper_cell.toml", None, SPEED, tmp_path) as ports:
        journal = tmp_path / "journal.sqlite"
        cell = wired_cell_file(tmp_path / "cell.toml", ports, journal)
        cell.write_text(cell.read_text() + f"\n[screen]\nbind = \"127.0.0.1\"\nport = {port}\n")
        p = start_run(cell, SPEED, tmp_path / "run.log", "--json")
        url = f"http://127.0.0.1:{port}/"
        wait_http(url + "state")
        browser.get(url)
        seen: list[str] = []
        touched: str | None = None
        answer = ""
        tries: list[tuple[str, str]] = []
        end = time.monotonic() + 240
        while p.poll() is None and time.monotonic() < end:
            task = browser.execute_script("return document.body.dataset.task")
            if task and (not seen or seen[-1] != task):
                seen.append(task)
                if touched is None and len(seen) >= 2 and len(tries) < 4:  # touch DONE
                    browser.execute_script("delete document.body.dataset.touch")
                    browser.find_element("id", "done").click()
                    t0, answer = time.monotonic(), ""
                    # the touch's answer, with the task the page showed at the touch
                    while not answer and time.monotonic() - t0 < 10:
                        answer = browser.execute_script("return document.body.dataset.touch")
                        time.sleep(0.02)
                    touch = json.loads(answer or "{}")
                    shown, answer = touch.get("task") or "", touch.get("result", "")
                    tries.append((shown, answer))
                    if answer == "refused":  # it ended before the touch arrived
                        continue
                    # accepted, or no answer within the page's second on a loaded machine:
                    # the journal says which (below)
                    touched = shown
                    shot = tmp_path / "screen.png"
                    browser.save_screenshot(str(shot))
                    fits = browser.execute_script(
                        "const e = document.documentElement;"
                        "return [e.scrollHeight <= innerHeight, e.scrollWidth <= innerWidth,"
                        " innerWidth, innerHeight]")
            time.sleep(0.02)
        rc, out = finish(p)
        assert rc == 0, (tmp_path / "run.log").read_text()[-3000:]
    result = json.loads(out)
    check_shift(result, cell)
    assert touched is not None and answer in ("accepted", "no_answer"), (seen, tries)
    assert fits[:2] == [True, True], fits
    assert shot.stat().st_size > 10_000
    _, recs = read_journal(journal)
    # the page followed the shift: the human's tasks in the order the journal started them
    started = [r["task"] for r in recs if r["kind"] == "task_started"
               and r["agent"] == "human"]
    it = iter(started)
    assert len(seen) >= 3 and all(t in it for t in seen), (seen, started)
    # the touch is a human message with via = screen, journaled and in the report
    # (a touch that came too late names the task it showed: refused, never the next task)
    touch = [r for r in recs if r["kind"] == "reply" and r.get("via") == "screen"]
    assert [(r["message"], r["task"]) for r in touch] == [("done", t) for t, _ in tries]
    assert [r["task"] for r in touch if r["accepted"]] == [touched], tries
    msgs = [m for j in report(journal)["jobs"] for m in j["messages"] if m.get("via")]
    assert ("done", touched, "accepted") in [(m["message"], m["task"], m["result"])
                                             for m in msgs]


def test_bound_elsewhere_input_needs_the_token(tmp_path: Path, browser) -> None:
    token = tmp_path / "screen.token"
    token.write_text("s3cret-token-0123456789\n")
    token.chmod(0o600)
    guarded = ScreenServer.from_cell({"bind": "127.0.0.2", "port": free_port(),
                                      "token_file": str(token)})
    open_view = ScreenServer("127.0.0.2", free_port())  # no token file: view-only
    for s in (guarded, open_view):
        s.start()
        s.publish(ScreenState(job="J1", level=1, cell_state="running", human_task="T7"))
    try:
        base = f"http://127.0.0.2:{guarded.port}"
        browser.get(base + "/")
        browser.find_element("id", "done").click()
        time.sleep(0.5)
        assert "Bearer" in browser.find_element("id", "answer").text
        assert guarded.take_presses() == []  # refused: nothing entered the scan

        def post(url: str, auth: str | None) -> tuple[int, dict]:
            req = urllib.request.Request(url + "/press", method="POST",
                                         data=json.dumps({"message": "done", "task": None})
                                         .encode(), headers={"Content-Type": "application/json"}
                                         | ({"Authorization": auth} if auth else {}))
            try:
                with urllib.request.urlopen(req, timeout=5) as r:
                    return r.status, json.loads(r.read())
            except urllib.error.HTTPError as e:
                return e.code, json.loads(e.read())

        assert post(base, "Bearer wrong")[0] == 401
        code, body = post(base, "Bearer s3cret-token-0123456789")
        assert code == 200 and body["result"] == "no_answer"  # entered; nobody answered
        assert [(p.message, p.task) for p in guarded.take_presses()] == [("done", None)]
        view = f"http://127.0.0.2:{open_view.port}"
        assert post(view, "Bearer s3cret-token-0123456789")[0] == 403
        browser.get(view + "/")
        time.sleep(0.5)
        assert not browser.find_element("id", "done").is_displayed()
    finally:
        guarded.close()
        open_view.close()
    loose = tmp_path / "loose.token"
    loose.write_text("s3cret-token-0123456789")
    loose.chmod(0o644)
    with pytest.raises(ValueError, match="readable by others"):
        ScreenServer.from_cell({"bind": "0.0.0.0", "port": 1, "token_file": str(loose)})
