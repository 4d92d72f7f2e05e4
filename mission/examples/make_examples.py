"""Regenerate the bundled example drawings (run: python -m mission.examples.make_examples).

square_circle.json: a square and then a circle "drawn by hand" in a 640×480 selfie image at
30 FPS: the pen moves with a smooth bell-shaped speed profile along each side (as a hand does,
slowing into corners), with camera-frame jitter on the timestamps and 1.5 px of landmark noise
(seeded), and a hand depth drifting gently around 0.55 m.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def _timeline(n: int, t0: float, rng: np.random.Generator) -> np.ndarray:
    dt = 1 / 30 + rng.normal(0, 0.002, n - 1).clip(-0.01, 0.01)
    return t0 + np.concatenate([[0.0], np.cumsum(dt)])


def _bell(n: int) -> np.ndarray:
    s = np.linspace(0, 1, n)
    return s - np.sin(2 * np.pi * s) / (2 * np.pi)


def square(rng: np.random.Generator, t0: float) -> dict:
    corners = np.array([[170, 370], [370, 370], [370, 170], [170, 170], [170, 370]], float)
    pts = [corners[0][None]]
    for a, b in itertools.pairwise(corners):
        s = _bell(45)[1:, None]
        pts.append(a + s * (b - a))
    p = np.concatenate(pts) + rng.normal(0, 1.5, (len(np.concatenate(pts)), 2))
    t = _timeline(len(p), t0, rng)
    depth = 0.55 + 0.03 * np.sin(np.linspace(0, 3, len(p))) + rng.normal(0, 0.005, len(p))
    return {"t_s": t.round(4).tolist(), "points_px": p.round(2).tolist(),
            "depth_m": depth.round(4).tolist(), "color_rgb": [255, 40, 40]}


def circle(rng: np.random.Generator, t0: float) -> dict:
    a = 2 * np.pi * _bell(150)
    p = np.column_stack([500 + 80 * np.cos(a), 270 - 80 * np.sin(a)])
    p += rng.normal(0, 1.5, p.shape)
    t = _timeline(len(p), t0, rng)
    depth = 0.55 + rng.normal(0, 0.005, len(p))
    return {"t_s": t.round(4).tolist(), "points_px": p.round(2).tolist(),
            "depth_m": depth.round(4).tolist(), "color_rgb": [40, 120, 255]}


def main() -> None:
    rng = np.random.default_rng(20210809)
    sq = square(rng, 0.0)
    ci = circle(rng, sq["t_s"][-1] + 1.5)
    doc = {"image_size_px": [640, 480], "strokes": [sq, ci]}
    (HERE / "square_circle.json").write_text(json.dumps(doc) + "\n")


if __name__ == "__main__":
    main()
