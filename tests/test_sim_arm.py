import pytest

from gripdrive.task import TaskSpec
from sim_devices.arm import SimArm

SPEC = TaskSpec()


@pytest.fixture(scope="module")
def arm():
    a = SimArm(SPEC, seed=3)
    yield a
    a.close()


@pytest.mark.parametrize("obj", range(SPEC.n_objects))
@pytest.mark.parametrize("grip", range(SPEC.n_grips))
def test_grasp_outcome_is_what_the_geometry_implies(arm, obj, grip):
    arm.reset(obj)
    x0 = arm.object_position()
    arm.select_grip(grip)
    assert arm.carriage_x() == pytest.approx(0.0, abs=1e-3)
    for k in range(1, SPEC.positions + 1):
        arm.move_to(k)
    assert arm.carriage_x() == pytest.approx(arm.travel_m, abs=3e-3), "the carriage really travelled"
    report = arm.grasp()
    expected = SPEC.grasp_fits(grip, obj)
    assert report.held is expected, (report, SPEC.grip_widths_mm[grip], SPEC.object_sizes_mm[obj])
    if expected:
        assert report.left_contact and report.right_contact
        assert arm.object_position()[2] > x0[2] + 0.03, "the object rose with the hand"
    else:
        assert not (report.left_contact and report.right_contact and report.object_rise_m > 0.03)


def test_reset_restores_the_scene_and_is_deterministic():
    def run(seed):
        a = SimArm(SPEC, seed=seed)
        out = []
        for obj, grip in [(0, 2), (1, 3), (0, 0)]:
            a.reset(obj)
            a.select_grip(grip)
            for k in range(1, SPEC.positions + 1):
                a.move_to(k)
            out.append((a.grasp().held, tuple(round(v, 9) for v in a.object_position())))
        a.close()
        return out
    assert run(5) == run(5)


def test_png_of_the_scene(tmp_path, arm):
    arm.reset(0)
    path = arm.render_png(tmp_path / "scene.png", 160, 120)
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 500
    rgb = arm.render_rgb(160, 120)
    assert rgb.shape == (120, 160, 3) and rgb.std() > 5, "an image, not a blank frame"
