"""Landmarks -> feature vector, after DronePaint (normalized landmarks, joint angles, distances).

Input points are (21, 3) in *isotropic* image units (pixels, or anything proportional to pixels
on both axes; use `HandLandmarks.landmarks_px`), image axes (u right, v down); z may be NaN for
2-D-only data. Normalization, in order:

1. translation: the wrist is the origin;
2. in-plane rotation: the palm's reference direction points up: the palm axis (wrist -> mean of
   the four finger MCPs) plus the normal of the knuckle line (index MCP -> pinky MCP) turned to
   the fingers' side and scaled by PALM_LENGTH_PER_WIDTH;
3. scale: divided by the palm size, the larger of the mean wrist-MCP length and
   PALM_LENGTH_PER_WIDTH x the knuckle-line width;
4. chirality: mirrored (x -> -x) so that the index MCP is left of the pinky MCP.

Steps 2 and 3 are built to survive foreshortening: a hand tipped toward or away from the camera
(pointing down, or at the lens) shortens its palm axis but not its knuckle line, a hand turned
edge-on the other way round, and whichever is less foreshortened sets the scale and (mostly) the
direction. With the palm axis alone (v2) such hands came out scaled up (1.9x at a 70 degree
tip; v3 1.03x) with an unstable rotation; v3 gained 0.4-0.5 points on Kazuhito's blocked
cross-validation.

Step 4 is geometric, not from the tracker's handedness label: two of the three training sets carry
no handedness, labels are swapped for unmirrored images, and in a 2-D projection a right hand seen
from the back *is* a left hand seen from the front, so a label could not decide it anyway. None of
the 8 gestures depends on which side of the hand faces the camera.

Features (FEATURE_VERSION "v3", FEATURE_DIM 312): normalized x, y (42); normalized z (21, zero if
unknown); all 210 pairwise 2-D distances; 15 finger-joint bend cosines in 2-D; the same 15 in 3-D
(zero if unknown); a has-z flag; and 8 *orientation* features — the image-frame unit directions
(after the chirality mirror, before the rotation) of the palm axis, the thumb (2 -> 4), the index
finger (5 -> 8) and wrist -> thumb tip. Without them thumbs-up and thumbs-down (a negative) are the
same hand rotated by 180 degrees. The 2-D part alone is enough to classify, so 2-D-only input
works.
"""

from __future__ import annotations

import numpy as np

from gesture.errors import LandmarkError
from gesture.hand import HandLandmarks

FEATURE_VERSION = "v3"
# median wrist-MCP length / knuckle-line width of frontal hands (1.33 in hagrid512, 1.39 in
# hagrid_landmarks_train, 1.23 in the webcam rows)
PALM_LENGTH_PER_WIDTH = 1.33
_MCPS = np.array([5, 9, 13, 17])
_CHAINS = [(0, 1, 2, 3, 4), (0, 5, 6, 7, 8), (0, 9, 10, 11, 12), (0, 13, 14, 15, 16),
           (0, 17, 18, 19, 20)]
# joint j bends between bone (a -> j) and bone (j -> b)
_JOINTS = np.array([(c[i - 1], c[i], c[i + 1]) for c in _CHAINS for i in range(1, 4)])
_IU, _JU = np.triu_indices(21, k=1)
_ORIENT = np.array([(2, 4), (5, 8), (0, 4)])
FEATURE_DIM = 42 + 21 + len(_IU) + 2 * len(_JOINTS) + 1 + 2 + 2 * len(_ORIENT)
_EPS = 1e-9


def canonical_points(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normalized (N, 21, 3) points (y up, palm reference up, palm size 1, canonical chirality), the
    (N,) boolean has-z mask and the (N, 8) image-frame orientation features (see module).
    Accepts (21, 2|3) or (N, 21, 2|3)."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim == 2:
        p = p[None]
    if p.ndim != 3 or p.shape[1] != 21 or p.shape[2] not in (2, 3):
        raise LandmarkError(f"points must have shape (N, 21, 2|3), got {p.shape}")
    if p.shape[2] == 2:
        p = np.concatenate([p, np.full((*p.shape[:2], 1), np.nan)], axis=2)
    if not np.all(np.isfinite(p[..., :2])):
        bad = np.flatnonzero(~np.all(np.isfinite(p[..., :2]), axis=(1, 2)))
        raise LandmarkError(f"NaN/inf x or y landmarks in row(s) {bad[:10].tolist()}")
    has_z = np.all(np.isfinite(p[..., 2]), axis=1)
    p = p - p[:, :1]
    p[..., 1] *= -1.0  # v down -> y up
    p[~has_z, :, 2] = 0.0
    axis = p[:, _MCPS, :2].mean(axis=1)
    p0 = p[..., :2].copy()
    knuckles = p[:, 17, :2] - p[:, 5, :2]
    normal = np.stack([-knuckles[:, 1], knuckles[:, 0]], axis=1)  # |normal| = knuckle width
    normal *= np.where(np.sum(normal * axis, axis=1) < 0, -1.0, 1.0)[:, None]
    ref = axis + PALM_LENGTH_PER_WIDTH * normal
    ang = np.arctan2(ref[:, 0], ref[:, 1])  # rotate so that ref -> +y
    c, s = np.cos(ang), np.sin(ang)
    x = c[:, None] * p[..., 0] - s[:, None] * p[..., 1]
    y = s[:, None] * p[..., 0] + c[:, None] * p[..., 1]
    p = np.stack([x, y, p[..., 2]], axis=2)
    length = np.linalg.norm(p[:, _MCPS, :2], axis=2).mean(axis=1)
    size = np.maximum(length, PALM_LENGTH_PER_WIDTH * np.linalg.norm(knuckles, axis=1))
    if np.any(size < _EPS):
        bad = np.flatnonzero(size < _EPS)
        raise LandmarkError(f"degenerate hand (palm size 0) in row(s) {bad[:10].tolist()}")
    p = p / size[:, None, None]
    flip = p[:, 5, 0] > p[:, 17, 0]
    p[flip, :, 0] *= -1.0
    # orientation in the image frame (y up): unrotated vectors, mirrored like the points
    vecs = np.concatenate([axis[:, None], p0[:, _ORIENT[:, 1]] - p0[:, _ORIENT[:, 0]]], axis=1)
    vecs[flip, :, 0] *= -1.0
    vecs /= np.maximum(np.linalg.norm(vecs, axis=2, keepdims=True), _EPS)
    orient = vecs.reshape(p.shape[0], -1)
    return p, has_z, orient


def _bend_cos(p: np.ndarray) -> np.ndarray:
    a = p[:, _JOINTS[:, 1]] - p[:, _JOINTS[:, 0]]
    b = p[:, _JOINTS[:, 2]] - p[:, _JOINTS[:, 1]]
    na = np.linalg.norm(a, axis=2)
    nb = np.linalg.norm(b, axis=2)
    return np.sum(a * b, axis=2) / np.maximum(na * nb, _EPS)


def features_from_points(points: np.ndarray) -> np.ndarray:
    """(N, FEATURE_DIM) float32 features from (N, 21, 2|3) isotropic image points (see module)."""
    p, has_z, orient = canonical_points(points)
    n = p.shape[0]
    xy = p[..., :2]
    d = np.linalg.norm(xy[:, _IU] - xy[:, _JU], axis=2)
    cos2 = _bend_cos(xy)
    cos3 = _bend_cos(p) * has_z[:, None]
    out = np.concatenate([xy.reshape(n, 42), p[..., 2], d, cos2, cos3,
                          has_z[:, None].astype(np.float64), orient], axis=1)
    return out.astype(np.float32)


def hand_features(hand: HandLandmarks) -> np.ndarray:
    """(FEATURE_DIM,) features of one tracked hand (uses its pixel-proportional landmarks)."""
    return features_from_points(hand.landmarks_px())[0]
