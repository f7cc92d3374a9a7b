"""Gesture sensors (implicit feedback) and explicit-feedback channels."""

from .base import (
    CombinedFeedback,
    ExplicitFeedback,
    Gesture,
    GestureClassifier,
    GestureSample,
    GestureSensor,
    Press,
    PressQueue,
    RollClassifier,
    SensorError,
    wrap_deg,
)

__all__ = ["CombinedFeedback", "ExplicitFeedback", "GestureClassifier", "GestureSensor", "GestureSample", "Gesture",
           "Press", "PressQueue", "RollClassifier", "SensorError", "wrap_deg"]
