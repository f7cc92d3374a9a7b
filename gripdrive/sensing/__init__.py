"""Gesture sensors (implicit feedback) and explicit-feedback channels."""

from .base import (
    CombinedFeedback,
    ExplicitFeedback,
    GestureClassifier,
    GestureSensor,
    HandSample,
    HandState,
    Press,
    PressQueue,
    RollClassifier,
    SensorError,
    wrap_deg,
)

__all__ = ["CombinedFeedback", "ExplicitFeedback", "GestureClassifier", "GestureSensor", "HandSample", "HandState",
           "Press", "PressQueue", "RollClassifier", "SensorError", "wrap_deg"]
