"""What a person sees while a run goes: the live line, press confirmations, clean lines in logs."""

import io
import subprocess
import sys

from gripdrive.app.progress import Progress
from gripdrive.control import EpisodeRecord
from gripdrive.devices.base import DeviceState, GraspState
from gripdrive.episode import EpisodeTracker
from gripdrive.task import Task, TaskSpec


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def tick(n, presses=0, gesture=0):
    return {"type": "tick", "tick": n, "episode": 0, "t": n / 10, "position": 2, "grip": 1, "gesture": gesture,
            "presses": presses, "reward": 0.0, "action": "toward_object", "command": "STEP"}


def test_the_live_line_shows_the_hand_and_confirms_a_press_at_once():
    err, out = Terminal(), io.StringIO()
    p = Progress(3, Task(TaskSpec()), quiet=False, live=True, err=err, out=out)
    p.tick(tick(1, gesture=1))
    p.tick(tick(2))  # within the redraw period: not drawn
    p.tick(tick(3, presses=1))  # a press is confirmed without waiting for the period
    shown = err.getvalue().split("\r\x1b[K")
    assert "tick 1" in shown[1] and "position 2" in shown[1] and "grip 2" in shown[1] and "gesture up" in shown[1]
    assert not any("tick 2" in s for s in shown)
    assert "tick 3" in shown[-1] and "PRESS counted (1 this episode)" in shown[-1]
    p.episode(EpisodeRecord(0, 0, 1, 1, 7, 1, -1.0, "grasped", 1))
    assert err.getvalue().endswith("\r\x1b[K"), "the live line is cleared before the episode line"
    assert out.getvalue().startswith("episode   1/3")


def test_nothing_but_episode_lines_when_not_a_terminal_or_on_a_virtual_clock():
    err = io.StringIO()
    p = Progress(1, Task(TaskSpec()), quiet=False, live=True, err=err, out=io.StringIO())
    p.tick(tick(1, presses=1))
    p.episode(EpisodeRecord(0, 0, 1, 1, 7, 1, -1.0, "grasped", 1))
    p.close()
    assert err.getvalue() == "" and not p.live
    assert not Progress(1, Task(TaskSpec()), quiet=False, live=False, err=Terminal()).live


def test_several_presses_in_one_tick_count_as_one():
    tracker = EpisodeTracker(Task(TaskSpec()))
    moving = DeviceState(position=1, grip=0, grasp=GraspState.NONE)
    tracker.begin(0)
    once = tracker.observe(moving, 1)
    tracker.begin(0)
    thrice = tracker.observe(moving, 3)
    assert thrice.reward == once.reward and tracker.state.presses == 1


def test_an_experiment_into_a_log_writes_no_carriage_returns(tmp_path):
    out = subprocess.run([sys.executable, "-m", "gripdrive", "experiment", "study", "--users", "2", "--episodes",
                          "2", "--out", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "\r" not in out.stderr and "blocks" in out.stderr
