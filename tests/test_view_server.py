"""The clinician's page without a browser: who may control the run, what a control does to the learner, what bad
input gets, and the replay of a finished run from its log."""

import asyncio
import json
import subprocess
import sys

import numpy as np
import pytest

aiohttp = pytest.importorskip("aiohttp")

from gripdrive.app.view.controls import RunControls  # noqa: E402
from gripdrive.app.view.model import ViewModel  # noqa: E402
from gripdrive.app.view.server import ViewServer  # noqa: E402
from gripdrive.clock import VirtualClock  # noqa: E402
from gripdrive.control import ControlLoop  # noqa: E402
from gripdrive.learner import PRODUCT_LEARNER, make_learner, shaping  # noqa: E402
from gripdrive.sensing.base import RollClassifier  # noqa: E402
from gripdrive.task import Task, TaskSpec  # noqa: E402
from sim_devices.device import SimArmDevice  # noqa: E402
from sim_devices.user import SimulatedUser, UserProfile  # noqa: E402
from sim_devices.world import SimEpisodes, UserWatches  # noqa: E402

TOKEN = "a-test-token-0123456789"


class LiveRun:
    """A kinematic sim run on a virtual clock with the page served beside it (as run --view does)."""

    def __init__(self, host="127.0.0.1", features="siv"):
        spec = TaskSpec()
        self.task = Task(spec)
        self.clock = VirtualClock()
        self.user = SimulatedUser(spec, UserProfile(), seed=1, clock=self.clock.now)
        self.device = SimArmDevice(spec, seed=0, backend="kinematic")
        self.agent = make_learner("sarsa", spec.n_actions, {**PRODUCT_LEARNER, "features": features}, 2)
        self.loop = ControlLoop(self.device, self.agent, self.task, self.user, self.user, RollClassifier(),
                                self.clock, SimEpisodes(self.device.place_object, self.user, spec.n_objects),
                                observers=[UserWatches(self.user)])
        self.log: list[dict] = []
        self.model = ViewModel(self.task, {"run_id": "test", "agent": features})
        self.loop.on_tick = self.model.tick
        self.model.loop, self.model.device, self.model.agent = self.loop, self.device, self.agent
        self.model.classifier = self.loop.classifier
        self.server = ViewServer(self.model, RunControls(self.model, self.loop, self.agent, self.log.append),
                                 host, 0, TOKEN)

    async def __aenter__(self):
        self.url = await self.server.start()
        self.base = f"http://127.0.0.1:{self.server.port}"
        self.session = aiohttp.ClientSession()
        self.task_ = asyncio.create_task(self.loop.run(10_000))
        await asyncio.sleep(0.05)
        return self

    async def __aexit__(self, *exc):
        self.loop.request_stop()
        await self.task_
        await self.session.close()
        await self.server.stop()

    async def control(self, body, headers=None, raw=None):
        h = {"X-Gripdrive-Token": TOKEN, "Content-Type": "application/json"} if headers is None else headers
        async with self.session.post(f"{self.base}/api/control", data=raw if raw is not None else json.dumps(body),
                                     headers=h) as r:
            return r.status, await r.json(content_type=None)


async def test_a_control_without_the_token_or_from_another_origin_is_refused_and_changes_nothing():
    async with LiveRun() as run:
        weights = run.agent.weights.copy()
        for headers in ({}, {"X-Gripdrive-Token": "wrong"},
                        {"X-Gripdrive-Token": TOKEN, "Origin": "http://evil.example"},
                        {"X-Gripdrive-Token": TOKEN, "Host": "evil.example"}):
            status, answer = await run.control({"action": "pause"}, headers=headers)
            assert status == 403 and answer["ok"] is False and answer["error"], headers
        status, _ = await run.control({"action": "reset"}, headers={"Origin": "http://evil.example"})
        assert status == 403
        assert run.loop.learning and not run.log
        run.loop.request_stop()
        await asyncio.sleep(0)
        assert np.count_nonzero(run.agent.weights) >= np.count_nonzero(weights) > 0, "nothing was reset"
        async with run.session.get(f"{run.base}/ws") as r:  # the live feed needs the token too
            assert r.status == 403
        async with run.session.get(f"{run.base}/report") as r:
            assert r.status == 403


@pytest.mark.parametrize("body,raw,needle", [
    (None, "not json at all", "not JSON"),
    ([1, 2], None, "JSON object"),
    ({"action": "launch"}, None, "action: one of"),
    ({"action": "prefer", "context": 99, "grip": 0}, None, "context"),
    ({"action": "prefer", "context": 0, "grip": "2"}, None, "grip"),
    ({"action": "prefer", "context": True, "grip": 1}, None, "context"),
    ({"action": "pause", "who": ""}, None, "who"),
    ({"action": "pause", "who": "x" * 500}, None, "who"),
])
async def test_malformed_controls_get_a_4xx_with_one_line_and_the_run_goes_on(body, raw, needle):
    async with LiveRun() as run:
        status, answer = await run.control(body, raw=raw)
        assert status == 400 and needle in answer["error"] and "\n" not in answer["error"]
        ticks = run.loop.tick_index
        await asyncio.sleep(0.05)
        assert run.loop.tick_index > ticks and not run.task_.done() and not run.log


async def test_a_huge_control_is_refused_before_it_is_read():
    async with LiveRun() as run:
        status, _ = await run.control(None, raw="{" + " " * 100_000 + "}")
        assert status == 413 and not run.task_.done()


async def test_pause_keeps_the_hand_working_greedily_without_learning_and_resume_learns_again():
    async with LiveRun() as run:
        status, answer = await run.control({"action": "pause", "who": "Dr. Ada"})
        assert status == 200 and run.log[-1]["who"] == "Dr. Ada" and run.log[-1]["action"] == "pause"
        await asyncio.sleep(0)
        frozen = run.agent.weights.copy()
        ticks = run.loop.tick_index
        episodes = run.loop.episodes_done
        while run.loop.episodes_done < episodes + 3:
            await asyncio.sleep(0.01)
        assert run.loop.tick_index > ticks and np.array_equal(run.agent.weights, frozen), "paused: nothing learned"
        await run.control({"action": "resume"})
        episodes = run.loop.episodes_done
        while run.loop.episodes_done < episodes + 3:
            await asyncio.sleep(0.01)
        assert not np.array_equal(run.agent.weights, frozen), "resumed: learning again"


@pytest.mark.parametrize("features", ["siv", "baseline"])
async def test_a_preferred_grip_for_a_context_becomes_the_learners_greedy_choice(features):
    async with LiveRun(features=features) as run:
        await run.control({"action": "pause"})
        await asyncio.sleep(0)
        contexts = run.model.contexts()
        for i, (_, obs, mask) in enumerate(contexts):
            before = int(np.argmax([run.agent.q_values(obs)[g] if mask[g] else -np.inf for g in range(4)]))
            wanted = (before + 1) % 4
            status, answer = await run.control({"action": "prefer", "context": i, "grip": wanted})
            assert status == 200 and answer["control"]["grip"] == wanted
            assert run.agent.greedy_action(obs, mask) == wanted
            assert run.model.history()["beliefs"]["contexts"][i]["pick"] == wanted
        status, _ = await run.control({"action": "reset"})
        assert status == 200 and not run.agent.weights.any()


def test_prefer_action_and_forget_are_plain_learner_functions():
    agent = make_learner("sarsa", 6, dict(PRODUCT_LEARNER), 0)
    obs = {"grip_width_mm": 0.0, "gesture": 1, "position": 0, "returning": 0, "grip_age": 0}
    mask = [1, 1, 1, 1, 0, 0]
    assert shaping.prefer_action(agent, obs, 2, mask, margin=0.5) == pytest.approx(0.5)
    q = agent.q_values(obs)
    assert agent.greedy_action(obs, mask) == 2 and q[2] == pytest.approx(max(q[[0, 1, 3]]) + 0.5)
    assert shaping.prefer_action(agent, obs, 2, mask, margin=0.5) == 0.0, "already preferred: no change"
    with pytest.raises(ValueError, match="not allowed"):
        shaping.prefer_action(agent, obs, 4, mask)
    shaping.forget(agent)
    assert not agent.weights.any()


def test_a_non_loopback_address_without_a_token_refuses_to_start(tmp_path):
    out = subprocess.run([sys.executable, "-m", "gripdrive", "run", "--fast", "--arm", "kinematic", "--episodes",
                          "1", "--view", "0.0.0.0:0", "--log", str(tmp_path / "x.jsonl")], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2 and "--view-token" in out.stderr and len(out.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.jsonl").exists(), "refused before anything ran"


async def test_a_non_loopback_server_serves_the_page_only_with_the_token():
    async with LiveRun(host="0.0.0.0") as run:
        async with run.session.get(f"{run.base}/") as r:
            assert r.status == 403
        async with run.session.get(f"{run.base}/?token={TOKEN}") as r:
            assert r.status == 200 and TOKEN in await r.text()
        assert run.server.url.endswith(f"?token={TOKEN}")


def test_view_replays_a_finished_run_from_its_log(tmp_path):
    log = tmp_path / "run.jsonl"
    out = subprocess.run([sys.executable, "-m", "gripdrive", "run", "--fast", "--arm", "kinematic", "--episodes",
                          "6", "--log", str(log), "--log-ticks", "--save", str(tmp_path / "w.npz")],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    proc = subprocess.Popen([sys.executable, "-m", "gripdrive", "view", str(log), "--learner",
                             str(tmp_path / "w.npz"), "--view", "127.0.0.1:0"], stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stderr.readline()
        assert line.startswith("view: http://127.0.0.1:"), line
        url = line.split()[1]

        async def fetch():
            async with aiohttp.ClientSession() as s:
                async with s.get(url) as r:
                    page = await r.text()
                token = page.split('gripdrive-token" content="')[1].split('"')[0]
                async with s.ws_connect(f"{url}ws?token={token}") as ws:
                    update = json.loads((await ws.receive()).data)
                async with s.post(f"{url}api/control", json={"action": "pause"},
                                  headers={"X-Gripdrive-Token": token}) as r:
                    return update, r.status

        update, status = asyncio.run(fetch())
        assert update["history"]["episodes_done"] == 6 and len(update["history"]["episodes"]) == 6
        assert update["history"]["beliefs"]["contexts"], "the saved learner's values are shown"
        assert update["now"]["mode"] == "replay" and update["now"]["tick"] is not None
        assert status == 409, "a replay has no controls"
    finally:
        proc.terminate()
        assert proc.wait(timeout=10) == 0


@pytest.mark.parametrize("content,needle", [("not json\n", "not JSON"), ('{"type": "episode"}\n', "run record"),
                                            ("[1]\n", "JSON object")])
def test_view_of_a_file_that_is_not_a_run_log_is_one_line(tmp_path, content, needle):
    bad = tmp_path / "bad.jsonl"
    bad.write_text(content)
    out = subprocess.run([sys.executable, "-m", "gripdrive", "view", str(bad), "--view", "127.0.0.1:0"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and needle in out.stderr and len(out.stderr.strip().splitlines()) == 1, out.stderr
