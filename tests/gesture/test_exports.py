import gesture


def test_all_is_sorted_and_complete():
    def isort_key(name):  # constants, then classes, then functions (ruff RUF022)
        return (0 if name.isupper() else 1 if name[0].isupper() else 2, name)

    assert gesture.__all__ == sorted(gesture.__all__, key=isort_key)
    for name in gesture.__all__:
        assert hasattr(gesture, name), name
    for name in ("HandLandmarks", "GestureClassifier", "GestureReading", "CommandRecognizer",
                 "Command", "MediaPipeHandTracker"):
        assert name in gesture.__all__
