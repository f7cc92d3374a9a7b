import pytest

from gripdrive.sensing import Gesture, GestureSample, RollClassifier, wrap_deg

UP, DOWN, UNK = Gesture.UP, Gesture.DOWN, Gesture.UNKNOWN


def sample(roll, t=0.0, hand="right", conf=0.9):
    return GestureSample(roll, hand, conf, t)


@pytest.mark.parametrize("roll,expected", [
    (-90, UP), (-46, UP), (-134, UP), (-45, UNK), (-135, UNK),
    (90, DOWN), (46, DOWN), (134, DOWN), (0, UNK), (180, UNK), (-180, UNK),
    (270, UP), (-270, DOWN), (-450, UP), (450, DOWN), (179.9, UNK), (-179.9, UNK), (360 + 100, DOWN),
])
def test_roll_table_including_the_wrap(roll, expected):
    assert RollClassifier().classify(sample(roll), now=0.0) is expected


def test_left_hand_is_mirrored():
    assert RollClassifier().classify(sample(90, hand="left"), 0.0) is UP


def test_hysteresis_holds_a_state_near_its_edge_but_not_beyond():
    c = RollClassifier(hysteresis_deg=10)
    assert c.classify(sample(-90), 0) is UP
    assert c.classify(sample(-40), 0) is UP, "inside the 10° band: stays up"
    assert c.classify(sample(-34), 0) is UNK, "beyond the band: leaves"
    assert c.classify(sample(-40), 0) is UNK, "entering needs the nominal interval"


def test_stale_and_low_confidence_samples_are_unknown():
    c = RollClassifier(stale_after_s=0.25, min_confidence=0.3)
    assert c.classify(sample(-90, t=1.0), now=1.2) is UP
    assert c.classify(sample(-90, t=1.0), now=1.26) is UNK
    assert c.classify(sample(-90, t=2.0, conf=0.2), now=2.0) is UNK
    assert c.classify(None, now=3.0) is UNK


def test_wrap_deg_range():
    assert wrap_deg(-180) == 180 and wrap_deg(540) == 180 and wrap_deg(-190) == 170
