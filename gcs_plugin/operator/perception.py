"""Perception: one hand (or none) per camera frame → a `GestureReading` and debounced operator
commands (the gesture package's classifier and `CommandRecognizer`)."""

from __future__ import annotations

from gesture.classifier import GestureClassifier, GestureReading
from gesture.commands import Command, CommandRecognizer
from gesture.hand import HandLandmarks


class Perception:
    """Hand → reading → commands. `hand` None means no hand in the frame."""

    def __init__(self, classifier: GestureClassifier, recognizer: CommandRecognizer) -> None:
        self.classifier = classifier
        self.recognizer = recognizer

    def step(self, hand: HandLandmarks | None,
             t_s: float) -> tuple[GestureReading | None, list[Command]]:
        reading = None if hand is None else self.classifier.classify(hand)
        return reading, self.recognizer.update(reading, hand, t_s)
