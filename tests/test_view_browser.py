"""The clinician's page in a real browser (headless Chromium, over the DevTools protocol): against a live
--fast sim run and against a log replay. Skipped where no Chromium is installed, unless
GRIPDRIVE_REQUIRE_BROWSER=1 (the test command sets it after installing Chromium itself)."""

import json
import os
import subprocess
import sys
import time

import pytest

pytest.importorskip("aiohttp")

from cdp import Browser, artifacts_dir, find_browser  # noqa: E402

if find_browser() is None:
    if os.environ.get("GRIPDRIVE_REQUIRE_BROWSER") == "1":
        raise RuntimeError("GRIPDRIVE_REQUIRE_BROWSER=1 but no Chromium is installed")
    pytest.skip("no Chromium on this machine (scripts/test.sh installs it)", allow_module_level=True)


def start(cmd, timeout=60):
    proc = subprocess.Popen([sys.executable, "-m", "gripdrive", *cmd], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if line.startswith("view: "):
            return proc, line.split()[1]
        assert line or proc.poll() is None, "the run ended before its page was up"
    raise AssertionError("no view address printed")


def stop(proc):
    proc.terminate()
    try:
        return proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()


async def test_the_page_follows_a_live_run_and_its_controls_act_on_the_learner(tmp_path):
    log = tmp_path / "run.jsonl"
    proc, url = start(["run", "--device", "sim", "--arm", "kinematic", "--fast", "--episodes", "100000",
                       "--log", str(log), "--view", "127.0.0.1:0"])
    shots = artifacts_dir() / "view"
    try:
        async with Browser(tmp_path / "profile") as b:
            await b.goto(url)
            await b.wait_for("window.gripdrive && window.gripdrive.updates > 2")
            first = await b.js("document.getElementById('hand-tick').textContent")
            await b.wait_for(f"document.getElementById('hand-tick').textContent !== {json.dumps(first)}")
            await b.wait_for("Number(document.getElementById('plot-presses').dataset.points) >= 5")
            await b.wait_for("document.getElementById('episodes').tBodies[0].rows.length >= 5")
            await b.wait_for("Number(document.getElementById('presses-total').textContent) > 0")
            await b.wait_for("document.getElementById('last-press').textContent.startsWith('episode')")
            assert await b.js("document.getElementById('link').textContent") == "live"
            assert await b.js("document.querySelectorAll('#beliefs tbody tr').length") == 3  # up, unknown, down

            await b.js("document.getElementById('who').value = 'Dr. Test'")
            await b.click("#pause")
            await b.wait_for("document.getElementById('learning-state').textContent.startsWith('paused')")
            row = 0
            before = await b.js(f"document.querySelectorAll('#beliefs tbody tr')[{row}].dataset.pick")
            wanted = (int(before) + 1) % 4 if before != "tie" else 0
            await b.js(f"document.querySelectorAll('#beliefs tbody tr')[{row}].querySelector('select').value = "
                       f"'{wanted}'")
            await b.click(f"#beliefs tbody tr:nth-child({row + 1}) .prefer-set")
            await b.wait_for(f"document.querySelectorAll('#beliefs tbody tr')[{row}].dataset.pick === '{wanted}'")
            await b.wait_for("document.getElementById('message').textContent === 'prefer: done'")
            await b.screenshot(shots / "live.png")

            await b.allow_downloads(tmp_path / "downloads")
            await b.click("#export")
            deadline = time.monotonic() + 20
            while not list((tmp_path / "downloads").glob("gripdrive-visit-*.html")):
                assert time.monotonic() < deadline, "no report downloaded"
                time.sleep(0.2)
            report = next((tmp_path / "downloads").glob("gripdrive-visit-*.html")).read_text()
            assert "<svg" in report and "What the hand has learned" in report and "Dr. Test" in report
            assert "http" not in report.replace("http://www.w3.org/2000/svg", ""), "self-contained"
            assert not [c for c in b.console if c.startswith("EXCEPTION")], b.console
    finally:
        assert stop(proc) in (0, 130)
    controls = [json.loads(line) for line in log.read_text().splitlines() if '"control"' in line]
    assert [c["action"] for c in controls] == ["pause", "prefer"] and {c["who"] for c in controls} == {"Dr. Test"}
    assert controls[1]["grip"] == wanted


async def test_the_page_shows_a_finished_run_from_its_log(tmp_path):
    log = tmp_path / "run.jsonl"
    done = subprocess.run([sys.executable, "-m", "gripdrive", "run", "--fast", "--arm", "kinematic", "--episodes",
                           "12", "--log", str(log), "--log-ticks", "--save", str(tmp_path / "w.npz")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    proc, url = start(["view", str(log), "--learner", str(tmp_path / "w.npz"), "--view", "127.0.0.1:0"])
    try:
        async with Browser(tmp_path / "profile") as b:
            await b.goto(url)
            await b.wait_for("document.getElementById('episodes-done').textContent === '12'")
            await b.wait_for("Number(document.getElementById('plot-steps').dataset.points) === 12")
            assert await b.js("document.getElementById('learning-state').textContent") == "replay"
            assert await b.js("getComputedStyle(document.getElementById('pause')).display") == "none"
            assert await b.js("document.querySelectorAll('#episodes tbody tr').length") == 12
            await b.screenshot(artifacts_dir() / "view" / "replay.png")
    finally:
        assert stop(proc) == 0
