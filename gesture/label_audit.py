"""A label audit: rows whose label contradicts the hand's own finger geometry ("disputed").

The shared webcam recordings hold runs of frames saved under one label while the hand was already
changing pose (an open hand saved as `Close`, a half-open hand as `Pointer`, see the data's
README: "the rest are real annotation noise"). Training on them teaches the wrong thing, and
scoring on them measures the recording, not the model. This module flags such rows by a rule that
does not involve any model, so it can be stated, checked and argued with:

A finger (index .. pinky) is *clearly extended* when it is straight in the image — the bend cosines
at its MCP (against the wrist -> MCP bone), PIP and DIP joints are above 0.5, 0.8 and 0.8 — and
MCP -> tip is longer than 0.7 palm sizes; it is *clearly folded* when its tip is nearer the
wrist than its PIP joint. Both are 2-D measures, rotation-, scale- and mirror-invariant. A row is
disputed when its label needs the opposite of what the hand clearly shows:

| label | disputed when |
|---|---|
| five | 2 or more fingers clearly folded |
| one | 3 or more fingers clearly extended |
| two | 3 or more fingers clearly folded |
| rock | all 4 fingers clearly folded |
| thumbs up | 2 or more fingers clearly extended |
| none, from a fist (`Close`, `fist`) | 3 or more fingers clearly extended |

`okay`, `three`, `four` and the other negatives (`stop`, `call`, ...) are never disputed: their
finger states vary too much for a rule this simple. Foreshortened fingers (aimed at the camera)
are neither clearly extended nor clearly folded, so the ambiguous 2-D views the model must learn
are kept.
"""

from __future__ import annotations

import numpy as np

_FINGERS = np.array([(5, 6, 7, 8), (9, 10, 11, 12), (13, 14, 15, 16), (17, 18, 19, 20)])
_FIST_LABELS = ("close", "fist")
EXTENDED_MIN_LENGTH_PALMS = 0.7


def _cos(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.sum(u * v, axis=-1) / np.maximum(
        np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1), 1e-12)


def finger_states(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(extended, folded): two (N, 4) boolean arrays for index .. pinky of (N, 21, 2|3) isotropic
    image points (only x, y are used)."""
    p = np.asarray(points, dtype=np.float64)[..., :2]
    p = p - p[:, :1]
    mcp, pip, dip, tip = (p[:, _FINGERS[:, k]] for k in range(4))
    palm = np.concatenate([np.linalg.norm(p[:, _FINGERS[:, 0]], axis=2),
                           np.linalg.norm(p[:, 5] - p[:, 17], axis=1)[:, None]], axis=1)
    palm = np.maximum(palm.mean(axis=1), 1e-12)[:, None]
    straight = ((_cos(mcp, pip - mcp) > 0.5) & (_cos(pip - mcp, dip - pip) > 0.8)
                & (_cos(dip - pip, tip - dip) > 0.8))
    extended = straight & (np.linalg.norm(tip - mcp, axis=2) > EXTENDED_MIN_LENGTH_PALMS * palm)
    folded = np.linalg.norm(tip, axis=2) < np.linalg.norm(pip, axis=2)
    return extended, folded


def disputed_rows(points: np.ndarray, labels: np.ndarray,
                  orig_labels: np.ndarray | None = None) -> np.ndarray:
    """(N,) boolean: rows whose label contradicts their finger geometry (see module table).
    `orig_labels` (the source's own labels) single out the fist negatives among `none`."""
    extended, folded = finger_states(points)
    n_ext, n_fold = extended.sum(axis=1), folded.sum(axis=1)
    labels = np.asarray(labels).astype(str)
    fist = np.zeros(len(labels), dtype=bool)
    if orig_labels is not None:
        fist = np.isin(np.char.lower(np.asarray(orig_labels).astype(str)), _FIST_LABELS)
    return (((labels == "five") & (n_fold >= 2))
            | ((labels == "one") & (n_ext >= 3))
            | ((labels == "two") & (n_fold >= 3))
            | ((labels == "rock") & (n_fold >= 4))
            | ((labels == "thumbs up") & (n_ext >= 2))
            | ((labels == "none") & fist & (n_ext >= 3)))
