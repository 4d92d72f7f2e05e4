"""Held-out figures by person (issue 16's "Done when"): never train and test on the same person.

`person_folds` puts every row with a person id into one of k folds by person: webcam author i
-> fold i (five authors, five folds: leave one author out), HaGRID users with ids (the
hagrid512 `val` rows and the relaxed-hand `no_gesture` rows; HaGRID's val users are disjoint
from its train users) spread over the folds by a seeded permutation. Rows without a person id
(hagrid_landmarks_train, the hagrid512 train rows) are in no fold: always trained on, never
scored. Fold f trains on everything outside fold f (temperature and reject thresholds fitted on
an inner validation split of the training side, `gesture.training.validation_mask`) and scores:

- `hagrid_people`: the fold's HaGRID users, 8 gestures + reject (hagrid512 val + no_gesture);
- `relaxed_rejected` (no_gesture rows read as `none`) and `thumbs_up_kept` (held-out thumbs up,
  HaGRID and webcam, read as thumbs up);
- `webcam` and `webcam_rotated`: the held-out author's rows, and those whose palm axis points
  more than 45 degrees from image-up (sideways, downward: Kazuhito's rotated hands);
- `streams`: `gesture.streams` of the fold's relaxed hands with the fold's own gesture rows
  spliced in (HaGRID val users and the held-out author), false commands per minute.
"""

from __future__ import annotations

import numpy as np

from gesture.datasets import CLASSES, RELAXED_FILE, LandmarkSet
from gesture.reject import RejectRule
from gesture.stats import proportion_ci
from gesture.streams import StreamScore, evaluate_streams
from gesture.training import WEBCAM_FILE, TrainConfig, error_counts, train, validation_mask

HAGRID512 = "hagrid512_landmarks_trainval.csv"
ROTATED_DEG = 45.0


def person_folds(data: LandmarkSet, k: int = 5, seed: int = 0) -> np.ndarray:
    """(N,) fold index per row, -1 for rows without a person id (see module)."""
    fold = np.full(len(data), -1)
    kz = data.source == WEBCAM_FILE
    for i, a in enumerate(np.unique(data.group[kz])):
        fold[kz & (data.group == a)] = i % k
    ids = (((data.source == HAGRID512) & (data.split == "val")) | (data.source == RELAXED_FILE))
    ids &= data.group != ""
    users = np.random.default_rng(seed).permutation(np.unique(data.group[ids]))
    for i, u in enumerate(users):
        fold[ids & (data.group == u)] = i % k
    return fold


def rotated_rows(points: np.ndarray, min_deg: float = ROTATED_DEG) -> np.ndarray:
    """(N,) bool: the palm axis (wrist -> mean finger MCP) is more than min_deg from image-up."""
    p = np.asarray(points)[..., :2]
    axis = p[:, [5, 9, 13, 17]].mean(axis=1) - p[:, 0]
    up = -axis[:, 1] / np.maximum(np.linalg.norm(axis, axis=1), 1e-12)  # v down
    return up < np.cos(np.deg2rad(min_deg))


def _rate(ok: np.ndarray) -> dict:
    ci = proportion_ci(int(ok.sum()), len(ok))
    return {"accuracy": float(ok.mean()) if len(ok) else None, "n": len(ok),
            "wrong": int((~ok).sum()),
            "ci95": None if ci is None else [round(ci[0], 4), round(ci[1], 4)]}


def holdout_by_person(data: LandmarkSet, cfg: TrainConfig, k: int = 5,
                      stream_minutes: float = 8.0, log=None,
                      folds: list[int] | None = None) -> dict:
    """Train once per person fold and score it (see module). `folds` limits which are run."""
    fold = person_folds(data, k, cfg.split_seed)
    pred = np.full(len(data), -1)
    probs = np.zeros((len(data), len(CLASSES)))
    scores: list[StreamScore] = []
    per_fold = {}
    for f in range(k) if folds is None else folds:
        test = fold == f
        inner = validation_mask(data, np.random.default_rng(cfg.split_seed + 1 + f)) & ~test
        clf, _ = train(data, inner, cfg, exclude=test)
        probs[test] = clf.probs_from_points(data.points[test])
        pred[test] = clf.reject.decide(probs[test])
        rel = test & (data.source == RELAXED_FILE)
        gest = test & (data.labels != "none")
        st = evaluate_streams(clf, data.points[rel], data.points[gest], data.labels[gest],
                              stream_minutes, seed=f)
        scores.append(st)
        per_fold[str(f)] = {"test_rows": int(test.sum()), "thresholds": clf.reject.to_json(),
                            "streams": {n: s.to_json() for n, s in st.items()}}
        if log is not None:
            log(f"person fold {f + 1}/{k}: {int(test.sum())} rows, relaxed-stream false "
                f"commands {st['relaxed'].n_false}")
    out = summarize(data, fold, pred, scores, per_fold)
    out["threshold_curve"] = threshold_curve(data, probs, pred >= 0)
    return out


def _target_masks(data: LandmarkSet, done: np.ndarray) -> dict[str, np.ndarray]:
    kz = done & (data.source == WEBCAM_FILE)
    return {"hagrid_people": done & ((data.source == HAGRID512) | (data.source == RELAXED_FILE)),
            "relaxed_rejected": done & (data.source == RELAXED_FILE),
            "thumbs_up_kept": done & (data.labels == "thumbs up"),
            "webcam_rotated": kz & rotated_rows(data.points)}


def threshold_curve(data: LandmarkSet, probs: np.ndarray, done: np.ndarray,
                    grid: tuple[float, ...] = (0.0, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99)
                    ) -> list[dict]:
    """The four accuracy targets of out-of-fold probabilities `probs` (rows `done`) if one
    common threshold t replaced the fitted per-class ones (t = 0: the most probable class).
    A threshold only turns gestures into `none`, so it buys relaxed hands rejected with thumbs
    up and webcam hands lost: the curve shows whether any t meets the targets together."""
    y = data.label_idx()
    masks = _target_masks(data, done)
    rows = []
    for t in grid:
        rule = RejectRule(tuple(0.0 if c == "none" else float(t) for c in CLASSES))
        ok = rule.decide(probs) == y
        rows.append({"threshold": t, **{k: round(float(ok[m].mean()), 4) if m.any() else None
                                        for k, m in masks.items()}})
    return rows


def summarize(data: LandmarkSet, fold: np.ndarray, pred: np.ndarray, scores: list,
              per_fold: dict) -> dict:
    """The "Done when" figures of out-of-fold decisions `pred` (-1 = not scored)."""
    y = data.label_idx()
    done = pred >= 0
    ok = pred == y
    hagrid = done & ((data.source == HAGRID512) | (data.source == RELAXED_FILE))
    rel = done & (data.source == RELAXED_FILE)
    tu = done & (y == CLASSES.index("thumbs up"))
    kz = done & (data.source == WEBCAM_FILE)
    rot = kz & rotated_rows(data.points)
    out = {
        "hagrid_people": {**_rate(ok[hagrid]), "errors": error_counts(y[hagrid], pred[hagrid])},
        "hagrid_people_gestures": _rate(ok[hagrid & (data.source == HAGRID512)]),
        "relaxed_rejected": _rate(ok[rel]),
        "relaxed_read_as": error_counts(y[rel], pred[rel]),
        "thumbs_up_kept": _rate(ok[tu]),
        "thumbs_up_hagrid_kept": _rate(ok[tu & (data.source == HAGRID512)]),
        "webcam": {a: _rate(ok[kz & (data.group == a)])
                   for a in map(str, np.unique(data.group[kz]))},
        "webcam_rotated": {**_rate(ok[rot]), "errors": error_counts(y[rot], pred[rot]),
                           "per_author": {a: _rate(ok[rot & (data.group == a)])
                                          for a in map(str, np.unique(data.group[rot]))}},
        "per_fold": per_fold,
    }
    for name in ("relaxed", "spliced"):
        out[f"streams_{name}"] = StreamScore.combine([s[name] for s in scores]).to_json()
    return out
