"""Where the shared data contradicts itself: relaxed hands that are fives by their fingers.

Issue 16 asks for two things the data cannot both give: ≥ 95 % of HaGRIDv2's relaxed hands
(`no_gesture`, labelled `none`) rejected, and ≥ 98 % of the webcam hands of a person never trained
on, most of them Kazuhito's open hands (`Open` = five) held sideways or down. Two measures of the
overlap, neither of which involves the gesture model:

- `open_relaxed_hands`: relaxed rows whose four fingers are all *clearly extended*
  (`gesture.label_audit.finger_states`: straight and longer than 0.7 palm sizes), i.e. an open
  hand by the same rule that disputes a `five` with folded fingers; and among them those whose
  fingers are spread like HaGRID's own `palm` photos (index-to-pinky angle at least the 10th
  percentile of the `palm` rows).
- `separability`: a classifier trained for this one distinction only (relaxed hands against
  fives; rotation, mirror and jitter augmented, 2-D, equal class weights) scored out of fold —
  relaxed hands by user, fives in contiguous blocks of each (source, person) recording, so every
  person's other recordings *are* trained on (an optimistic setting for the webcam people). For
  the share of relaxed hands rejected at 90 / 95 / 99 %, it reports the share of each group's
  fives kept. What this dedicated classifier cannot separate with the person's other recordings
  trained on, the 9-class model can hardly separate on a person it never saw.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from gesture.datasets import RELAXED_FILE, LandmarkSet
from gesture.features import features_from_points
from gesture.holdout import rotated_rows
from gesture.label_audit import finger_states

_FINGER_DIRS = ((5, 8), (17, 20))  # index, pinky: MCP -> tip


def index_pinky_angle_deg(points: np.ndarray) -> np.ndarray:
    """(N,) angle between the index and pinky fingers (MCP -> tip) in the image, degrees."""
    p = np.asarray(points, dtype=np.float64)[..., :2]
    (a, b), (c, d) = _FINGER_DIRS
    u, v = p[:, b] - p[:, a], p[:, d] - p[:, c]
    cos = np.sum(u * v, axis=1) / np.maximum(
        np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1), 1e-12)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def open_relaxed_hands(data: LandmarkSet) -> dict:
    """Relaxed rows that are open hands by their fingers (see module): counts and row indices."""
    rel = np.flatnonzero(data.source == RELAXED_FILE)
    ext, _ = finger_states(data.points[rel])
    open_ = ext.all(axis=1)
    palm = data.orig_label == "palm"
    spread_min = float(np.percentile(index_pinky_angle_deg(data.points[palm]), 10)) \
        if palm.any() else 0.0
    spread = open_ & (index_pinky_angle_deg(data.points[rel]) >= spread_min)
    return {"n_relaxed": len(rel), "four_fingers_extended": int(open_.sum()),
            "spread_like_a_palm": int(spread.sum()), "palm_spread_min_deg": round(spread_min, 1),
            "rows_spread": rel[spread].tolist()}


def _augment(points: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """In-plane rotation by any angle, mirroring and 2 % palm jitter; 2-D (z NaN)."""
    q = points[..., :2] - points[:, :1, :2]
    th = rng.uniform(-np.pi, np.pi, len(q))
    c, s = np.cos(th)[:, None], np.sin(th)[:, None]
    x, y = c * q[..., 0] - s * q[..., 1], s * q[..., 0] + c * q[..., 1]
    x = x * np.where(rng.random(len(q)) < 0.5, -1.0, 1.0)[:, None]
    q = np.stack([x, y], axis=2)
    q = q + rng.normal(0, 0.02, q.shape) * np.linalg.norm(q[:, 9], axis=1)[:, None, None]
    return np.concatenate([q, np.full((*q.shape[:2], 1), np.nan)], axis=2)


def _fit_binary(points: np.ndarray, y: np.ndarray, rng: np.random.Generator,
                epochs: int) -> tuple[nn.Module, np.ndarray, np.ndarray]:
    f0 = features_from_points(_augment(points, rng))
    mu, sd = f0.mean(axis=0), f0.std(axis=0) + 1e-3
    net = nn.Sequential(nn.Linear(f0.shape[1], 128), nn.ReLU(), nn.Dropout(0.3),
                        nn.Linear(128, 1))
    opt = torch.optim.AdamW(net.parameters(), lr=1e-3, weight_decay=1e-3)
    w = np.where(y == 0, 1.0 / max(np.sum(y == 0), 1), 1.0 / max(np.sum(y == 1), 1))
    w_t, y_t = torch.tensor(w / w.mean()).float(), torch.tensor(y).float()
    for _ in range(epochs):
        x = torch.from_numpy((features_from_points(_augment(points, rng)) - mu) / sd).float()
        perm = torch.from_numpy(rng.permutation(len(x)))
        for i in range(0, len(x), 256):
            b = perm[i:i + 256]
            loss = (nn.functional.binary_cross_entropy_with_logits(
                net(x[b])[:, 0], y_t[b], reduction="none") * w_t[b]).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    return net.eval(), mu, sd


def _folds(data: LandmarkSet, rel: np.ndarray, five: np.ndarray, k: int,
           rng: np.random.Generator) -> np.ndarray:
    """Fold per row of [rel, five]: relaxed by user, fives in k contiguous blocks per person."""
    users = rng.permutation(np.unique(data.group[rel]))
    of_user = {u: i % k for i, u in enumerate(users)}
    fold = np.empty(len(rel) + len(five), dtype=int)
    fold[:len(rel)] = [of_user[g] for g in data.group[rel]]
    keys = np.char.add(np.char.add(data.source[five].astype(str), "|"),
                       data.group[five].astype(str))
    for key in np.unique(keys):
        rows = np.flatnonzero(keys == key)
        for i, block in enumerate(np.array_split(rows, k)):
            fold[len(rel) + block] = i
    return fold


def separability(data: LandmarkSet, k: int = 5, epochs: int = 60, seed: int = 0,
                 reject_levels: tuple[float, ...] = (0.90, 0.95, 0.99)) -> dict:
    """Relaxed hands vs fives, out of fold (see module): {"auc", "levels": {level: {group:
    share of its fives kept, n}}}. Groups: "hagrid" (both HaGRID files), and each webcam author's
    upright and rotated (`gesture.holdout.rotated_rows`) fives apart."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    rel = np.flatnonzero(data.source == RELAXED_FILE)
    five = np.flatnonzero(data.labels == "five")
    rows = np.r_[rel, five]
    y = np.r_[np.zeros(len(rel)), np.ones(len(five))]
    fold = _folds(data, rel, five, k, rng)
    score = np.zeros(len(rows))
    for f in range(k):
        net, mu, sd = _fit_binary(data.points[rows[fold != f]], y[fold != f], rng, epochs)
        x = (features_from_points(_two_d(data.points[rows[fold == f]])) - mu) / sd
        with torch.inference_mode():
            score[fold == f] = net(torch.from_numpy(x).float())[:, 0].numpy()
    group = np.where(np.char.startswith(data.source[rows].astype(str), "hagrid"), "hagrid",
                     data.group[rows].astype(str))
    turned = rotated_rows(data.points[rows]) & (group != "hagrid")
    group = np.where(turned, np.char.add(group, " rotated"), group)
    pos, neg = score[y == 1], score[y == 0]
    out: dict = {"auc": float(np.mean(pos[:, None] > neg[None, :])), "n_relaxed": len(rel),
                 "levels": {}}
    for level in reject_levels:
        t = float(np.quantile(neg, level))
        out["levels"][f"{level:.2f}"] = {
            str(g): {"fives_kept": float(np.mean(score[(y == 1) & (group == g)] > t)),
                     "n": int(np.sum((y == 1) & (group == g)))}
            for g in np.unique(group[y == 1])}
    return out


def _two_d(points: np.ndarray) -> np.ndarray:
    p = np.array(points, dtype=np.float64)
    p[..., 2] = np.nan
    return p
