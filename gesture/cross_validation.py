"""Cross-validation of the gesture classifier over whole recordings and whole people.

`blocked_cross_validation` scores *every* webcam row (`dronepaint gesture train --report-cv`):
k contiguous blocks per (author, label) recording (`webcam_blocks`), each held out once with a
15-row buffer on both sides, so no model sees the frames next to the ones it is scored on.

`leave_one_out` is the honest check for new people: one training per webcam author (and one
without the whole hagrid_landmarks_train file, `leave_one_out_units`), measured on the rows left
out (`dronepaint gesture train --report-loso`).

Every training is `gesture.training.train` with the given `TrainConfig`.
"""

from __future__ import annotations

import numpy as np

from gesture.datasets import CLASSES, LandmarkSet
from gesture.label_audit import disputed_rows
from gesture.training import WEBCAM_FILE, TrainConfig, error_counts, train

__all__ = ["blocked_cross_validation", "leave_one_out", "leave_one_out_units", "webcam_blocks"]


def webcam_blocks(data: LandmarkSet, k: int = 5,
                  buffer_rows: int = 15) -> list[tuple[np.ndarray, np.ndarray]]:
    """Blocked k-fold folds over the webcam recordings: every (author, label) run of rows, in file
    order, is cut into k contiguous blocks; fold i tests block i of every run and keeps it and
    `buffer_rows` rows on each side of it out of training (neighbouring frames of a recording are
    near copies). Returns (test, left_out) masks per fold."""
    folds = [(np.zeros(len(data), dtype=bool), np.zeros(len(data), dtype=bool))
             for _ in range(k)]
    kz = data.source == WEBCAM_FILE
    for author in np.unique(data.group[kz]):
        for lab in CLASSES:
            rows = np.flatnonzero(kz & (data.group == author) & (data.labels == lab))
            for (test, out), block in zip(folds, np.array_split(np.arange(len(rows)), k),
                                          strict=True):
                if len(block):
                    test[rows[block]] = True
                    out[rows[max(0, block[0] - buffer_rows):block[-1] + 1 + buffer_rows]] = True
    return folds


def blocked_cross_validation(data: LandmarkSet, cfg: TrainConfig, k: int = 5,
                             buffer_rows: int = 15, log=None) -> dict:
    """Every webcam row predicted by a model that never saw its stretch of the recording (see
    `webcam_blocks`; k trainings): {author: {accuracy, n, accuracy_undisputed, n_disputed,
    per_fold, errors}}. Unlike the last-20 % validation, every pose the author recorded,
    including the rotated and downward hands near the ends of the recordings, is scored."""
    probs = np.zeros((len(data), len(CLASSES)))
    fold_of = np.full(len(data), -1)
    pred_all = np.zeros(len(data), dtype=np.int64)
    for i, (test, out) in enumerate(webcam_blocks(data, k, buffer_rows)):
        clf, _ = train(data, out, cfg)
        probs[test] = clf.probs_from_points(data.points[test])
        pred_all[test] = clf.predict_points(data.points[test])
        fold_of[test] = i
        if log is not None:
            log(f"blocked fold {i + 1}/{k} done")
    pred, y = pred_all, data.label_idx()
    ok = pred == y
    fair = ~disputed_rows(data.points, data.labels, data.orig_label)
    res: dict = {}
    kz = (data.source == WEBCAM_FILE) & (fold_of >= 0)
    for a in np.unique(data.group[kz]):
        m = kz & (data.group == a)
        res[str(a)] = {
            "accuracy": float(ok[m].mean()), "n": int(m.sum()),
            "accuracy_undisputed": float(ok[m & fair].mean()), "n_disputed": int((m & ~fair).sum()),
            "per_fold": [round(float(ok[m & (fold_of == i)].mean()), 4) for i in range(k)],
            "errors": error_counts(y[m], pred[m])}
    return res


def leave_one_out_units(data: LandmarkSet) -> list[tuple[str, np.ndarray]]:
    """Held-out units for `leave_one_out`: each webcam author, and the whole
    hagrid_landmarks_train file (a MediaPipe version and a set of people never seen). The
    hagrid512 file is never held out whole: it alone has `three` and `four`, and its train rows
    carry no user ids (its val rows are person-disjoint already)."""
    units = []
    kz = data.source == WEBCAM_FILE
    for a in np.unique(data.group[kz]):
        units.append((f"author:{a}", kz & (data.group == a)))
    ht = data.source == "hagrid_landmarks_train.csv"
    if ht.any():
        units.append(("source:hagrid_landmarks_train.csv", ht))
    return units


def leave_one_out(data: LandmarkSet, cfg: TrainConfig, log=None,
                  units: list[tuple[str, np.ndarray]] | None = None,
                  keep_probs: bool = False) -> dict:
    """Train once per unit on all rows outside it and measure on it: {unit: {accuracy, n,
    errors: {"true->pred": count}, per_source_label: {source label: {accuracy, n}}}} (plus the
    unit's out-of-fold `probs` (n, classes) array if keep_probs). One full training per unit
    (30 s or so each)."""
    out: dict = {}
    for name, mask in (leave_one_out_units(data) if units is None else units):
        clf, _ = train(data, mask, cfg)
        held = data.subset(mask)
        probs = clf.probs_from_points(held.points)
        pred = clf.reject.decide(probs)
        y = held.label_idx()
        ok = pred == y
        out[name] = {"accuracy": float(np.mean(ok)), "n": int(mask.sum()),
                     "errors": error_counts(y, pred),
                     "per_source_label": {
                         str(lab): {"accuracy": float(ok[held.orig_label == lab].mean()),
                                    "n": int(np.sum(held.orig_label == lab))}
                         for lab in np.unique(held.orig_label)}}
        if keep_probs:
            out[name]["probs"] = probs
        if log is not None:
            log(f"leave out {name}: accuracy {out[name]['accuracy']:.4f} on {out[name]['n']}")
    return out
