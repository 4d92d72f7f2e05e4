"""Training the gesture classifier on the shared real datasets (seeded, a minute or two on 1 core).

Validation split (by person where the data allows it):
- hagrid512_landmarks_trainval: the rows of HaGRID's own `val` split — HaGRID splits by user, so
  these are people never seen in training ("held-out people");
- hagrid_landmarks_train: no person ids in the file, so a stratified random 15 % (NOT
  person-disjoint: said so in the metrics);
- kazuhito_format_keypoints: per (author, label) the last 20 % of the rows in file order — the
  recordings are sequential, so this is a later, contiguous stretch of each recording session
  (the hardest one: Kazuhito's rotated, downward and camera-aimed hands cluster there).

Rows whose label contradicts their finger geometry (`gesture.label_audit`, 45 of 10,317) are
left out of training (`drop_disputed`), and every metric is also given on the undisputed rows.
Cross-validation over whole recordings and people (`--report-cv`, `--report-loso`) is in
`gesture.cross_validation`.

Augmentation (fresh each epoch, on the points before features): small out-of-plane 3-D rotation
(rows with z); in-plane rotation by any angle, except at most `small_rot_deg` for thumbs up and
`none` (thumbs up and thumbs down, a `none`, differ only by their orientation); scale; anisotropic
aspect (wide for rows whose image size is unknown); landmark jitter; random mirroring; dropping z.
Out-of-plane tilt (up to `tilt_deg`) followed by dropping z (`drop_z_p`) turns the 3-D HaGRID
rows into 2-D views from other angles, like the webcam rows; optional `foreshorten_deg` squashes
2-D rows along a random direction (the affine stand-in for tilting a flat hand; measured neutral,
off by default). The loss weights every (source, label) cell equally so that no source's largest
class dominates, the webcam cells `webcam_weight` times (3) more: they are the operator's view.
Thumbs up is the take-off command, so its upside-down copies (turned by
180 +- `inverted_range_deg`) are added as `none` (a thumbs down): without them any odd hand
(fists, pointers seen edge-on, hands pointing down) was readily called a thumbs up. The loss uses
label smoothing (the shared data has real annotation noise: runs of frames recorded under one
label while the hand was changing pose). Temperature scaling is fitted on the
validation split (min NLL), so smoothing does not leave the confidences too low.

Relaxed hands and hard negatives (issue 16): HaGRIDv2's `no_gesture` rows (2-D) are trained on as
`none`, their (source, label) cell weighed `relaxed_weight` (2) times a normal cell; the hard
negatives of `gesture.hard_negatives` (hands in transition between two gestures of one person,
partial hands cut by an image border) are made from the training rows only and weighed
`transition_weight` / `partial_weight` (0.5) of a cell, so the reject class learns "no gesture"
without eating `one` and `five`. Like every `none` row they are turned in-plane by at most
`small_rot_deg`: turned freely (`free_rotation_sources`) the relaxed hands took Kazuhito's
downward and sideways fives and pointers with them (held out by person: 71.5 % of his rows right,
2131 rotated webcam hands 70.4 %). After training, the
temperature and then the per-class reject thresholds (`gesture.reject`) are fitted on the
validation rows, then lifted to a common floor at which `relaxed_reject_target` (97 %) of the
validation relaxed hands are rejected (`raise_to_reject`); every reported accuracy is of the
decision after the reject rule. The floor is chosen on validation rows only. Applied to the
held-out-by-person figures of two trainings of this recipe without it, it moved relaxed hands
rejected 94.3 / 94.8 % -> 96.5 / 96.9 %, thumbs up and rotated webcam hands unchanged (targets
0.95 and 0.97 were tried on those figures; 0.97 was kept, so they are not an unbiased measure).

HaGRID's `mute` (an index finger held up to the lips) is trained as `one` (`relabel_orig`): in
landmarks it is a pointing hand seen edge-on, and none of the gestures depends on which side of
the hand faces the camera. As `none` it taught the model that a pointer seen from the side is no
`one`: held out by person, Kazuhito's pointers and downward hands paid for it (rotated webcam
hands 72.1 % -> 76.0 %, mean of three seeds; the other figures within their seed spread).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from gesture.classifier import GestureClassifier, GestureNet
from gesture.datasets import CLASSES, RELAXED_FILE, LandmarkSet
from gesture.errors import ConfigError
from gesture.features import features_from_points
from gesture.hard_negatives import (
    PARTIAL_SOURCE,
    TRANSITION_SOURCE,
    NegativeConfig,
    hard_negatives,
)
from gesture.label_audit import disputed_rows
from gesture.reject import accept_rates, fa_miss_curve, fit_thresholds, raise_to_reject

WEBCAM_FILE = "kazuhito_format_keypoints.csv"


@dataclass(frozen=True)
class TrainConfig:
    seed: int = 0
    split_seed: int = 0              # validation split (its own seed: seeds compare on one split)
    epochs: int = 80
    batch_size: int = 256
    lr: float = 2e-3
    weight_decay: float = 1e-3
    hidden: tuple[int, int] = (256, 128)
    dropout: float = 0.3
    jitter_palm: float = 0.04        # landmark noise, std as a fraction of the palm size
    tilt_deg: float = 40.0           # out-of-plane rotation range (rows with z)
    aspect_known: float = 0.08       # +- log-aspect range, rows with a known image size
    aspect_unknown: float = 0.30     # +- log-aspect range, rows with unknown image size
    drop_z_p: float = 0.6            # then seen as 2-D only, like the webcam rows
    small_rot_deg: float = 25.0      # in-plane rotation range for orientation-bound classes
    orientation_bound: tuple[str, ...] = ("thumbs up", "none")  # labels ...
    orientation_bound_orig: tuple[str, ...] = ()                # ... and source labels
    threads: int = 1
    label_smoothing: float = 0.1     # annotation noise (see module)
    foreshorten_deg: float = 0.0     # 2-D rows: affine stand-in for an out-of-plane tilt
    inverted_negatives: tuple[str, ...] = ("thumbs up",)  # upside-down copies are `none`
    inverted_range_deg: float = 60.0          # ... turned by 180 +- this
    webcam_weight: float = 3.0       # loss weight of the webcam file's rows relative to HaGRID's
    drop_disputed: bool = True       # leave out rows whose label contradicts their fingers
    relaxed_weight: float = 2.0      # HaGRIDv2 no_gesture cell, relative to a normal cell
    transition_weight: float = 0.5   # hard negatives (gesture.hard_negatives), per cell
    partial_weight: float = 0.5
    transitions_per_person: int = 300
    partials: int = 600
    free_rotation_sources: tuple[str, ...] = ()  # sources whose `none` rows turn freely
    false_accept_cost: float = 2.0   # reject thresholds (gesture.reject)
    threshold_ceiling: float = 0.97  # ... never above this
    relaxed_val_share: float = 0.25  # of the no_gesture users, validated on
    relabel_orig: tuple[str, ...] = ("mute:one",)  # "source label:class", trained as that class
    relaxed_reject_target: float = 0.97  # thresholds lifted till this share of val relaxed

    @classmethod
    def from_json(cls, obj: dict) -> TrainConfig:
        """The config a model's metadata recorded (`config`; JSON lists back to tuples)."""
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in obj.items()})


def relabelled(data: LandmarkSet, rules: tuple[str, ...]) -> LandmarkSet:
    """`data` with the rows of each rule's source label ("mute:one") labelled as its class."""
    if not rules:
        return data
    labels = data.labels.astype(f"<U{max(len(c) for c in CLASSES)}")
    for rule in rules:
        orig, sep, lab = rule.partition(":")
        if not sep or lab not in CLASSES:
            raise ConfigError(f"relabel rule {rule!r}: need 'source label:class', class one of "
                              f"{list(CLASSES)}")
        labels[data.orig_label == orig] = lab
    return LandmarkSet(data.points, labels, data.source, data.group, data.split,
                       data.aspect_known, data.orig_label)


def validation_mask(data: LandmarkSet, rng: np.random.Generator,
                    share: float = 0.25) -> np.ndarray:
    """Boolean mask of validation rows (see module docstring; `share` of the relaxed-hand users
    too, person-disjoint)."""
    val = np.zeros(len(data), dtype=bool)
    val |= (data.source == "hagrid512_landmarks_trainval.csv") & (data.split == "val")
    ht = np.flatnonzero(data.source == "hagrid_landmarks_train.csv")
    for lab in CLASSES:
        rows = ht[data.labels[ht] == lab]
        if len(rows):
            pick = rng.choice(rows, size=round(0.15 * len(rows)), replace=False)
            val[pick] = True
    kz = data.source == WEBCAM_FILE
    for author in np.unique(data.group[kz]):
        for lab in CLASSES:
            rows = np.flatnonzero(kz & (data.group == author) & (data.labels == lab))
            if len(rows):
                val[rows[int(np.floor(0.8 * len(rows))):]] = True
    val |= relaxed_validation_mask(data, rng, share)
    return val


def relaxed_validation_mask(data: LandmarkSet, rng: np.random.Generator,
                            share: float = 0.25) -> np.ndarray:
    """Rows of a random `share` of the relaxed-hand (no_gesture) users."""
    rel = data.source == RELAXED_FILE
    users = np.unique(data.group[rel])
    pick = rng.choice(users, size=round(share * len(users)), replace=False) if len(users) else []
    return rel & np.isin(data.group, pick)


def augment(points: np.ndarray, aspect_known: np.ndarray, cfg: TrainConfig,
            rng: np.random.Generator, small_rot: np.ndarray | None = None,
            inverted: np.ndarray | None = None) -> np.ndarray:
    """A randomly perturbed copy of (N, 21, 3) isotropic points (z may be NaN). Rows flagged in
    `small_rot` are rotated in-plane by at most `cfg.small_rot_deg`, rows flagged in `inverted`
    by 180 +- `cfg.inverted_range_deg` degrees, the others by any angle."""
    p = points - points[:, :1]
    n = p.shape[0]
    has_z = np.all(np.isfinite(p[..., 2]), axis=1)
    # out-of-plane tilt (about the image x and y axes) for rows with z
    ax, ay = np.deg2rad(rng.uniform(-cfg.tilt_deg, cfg.tilt_deg, (2, n)))
    z = np.where(has_z[:, None], p[..., 2], 0.0)
    y1 = np.cos(ax)[:, None] * p[..., 1] - np.sin(ax)[:, None] * z
    z1 = np.sin(ax)[:, None] * p[..., 1] + np.cos(ax)[:, None] * z
    x2 = np.cos(ay)[:, None] * p[..., 0] + np.sin(ay)[:, None] * z1
    z2 = -np.sin(ay)[:, None] * p[..., 0] + np.cos(ay)[:, None] * z1
    p = np.where(has_z[:, None, None], np.stack([x2, y1, z2], axis=2), p)
    # anisotropic aspect (pixel grid / unknown image size), applied in the image frame
    rngw = np.where(aspect_known, cfg.aspect_known, cfg.aspect_unknown)
    a = np.exp(rng.uniform(-1, 1, n) * rngw)
    p[..., 1] *= a[:, None]
    if cfg.foreshorten_deg > 0:
        # a plane tilted by t about an in-plane axis at angle phi, seen from afar: the component
        # across that axis shrinks by cos t (rows without z, which cannot be tilted in 3-D)
        phi = rng.uniform(-np.pi, np.pi, n)
        f = np.cos(np.deg2rad(rng.uniform(0, cfg.foreshorten_deg, n)))
        f = np.where(has_z, 1.0, f)
        u = np.stack([np.cos(phi), np.sin(phi)], axis=1)  # direction that shrinks
        along = np.einsum("nkd,nd->nk", p[..., :2], u)
        p[..., :2] -= ((1.0 - f)[:, None] * along)[..., None] * u[:, None, :]
    # in-plane rotation, scale, mirror
    th = rng.uniform(-np.pi, np.pi, n)
    if small_rot is not None:
        lim = np.deg2rad(cfg.small_rot_deg)
        th = np.where(small_rot, rng.uniform(-lim, lim, n), th)
    if inverted is not None and inverted.any():
        lim = np.deg2rad(cfg.inverted_range_deg)
        th = np.where(inverted, np.pi + rng.uniform(-lim, lim, n), th)
    c, s = np.cos(th)[:, None], np.sin(th)[:, None]
    x, y = c * p[..., 0] - s * p[..., 1], s * p[..., 0] + c * p[..., 1]
    sc = np.exp(rng.uniform(-0.5, 0.5, n))[:, None]
    mirror = np.where(rng.random(n) < 0.5, -1.0, 1.0)[:, None]
    p = np.stack([x * sc * mirror, y * sc, p[..., 2] * sc], axis=2)
    palm = np.linalg.norm(p[:, 9, :2], axis=1)
    p = p + rng.normal(0, 1, p.shape) * (cfg.jitter_palm * palm)[:, None, None]
    drop = has_z & (rng.random(n) < cfg.drop_z_p)
    p[drop, :, 2] = np.nan
    p[~has_z, :, 2] = np.nan
    return p


def sample_weights(data: LandmarkSet, webcam_weight: float = 1.0) -> np.ndarray:
    """Every (source, label) cell weighs the same, the webcam file's cells `webcam_weight`
    times as much (its rows are the operator's view: 2-D, mirrored, any orientation)."""
    keys = np.char.add(np.char.add(data.source.astype(str), "|"), data.labels.astype(str))
    _, inv, counts = np.unique(keys, return_inverse=True, return_counts=True)
    w = (1.0 / counts[inv]) * np.where(data.source == WEBCAM_FILE, webcam_weight, 1.0)
    return w / w.mean()


def fit_temperature(logits: np.ndarray, y: np.ndarray) -> float:
    """Temperature minimizing the NLL of softmax(logits / T) on held-out rows (grid in log T)."""
    best_t, best = 1.0, np.inf
    for t in np.exp(np.linspace(np.log(0.25), np.log(8.0), 121)):
        z = logits / t
        z = z - z.max(axis=1, keepdims=True)
        nll = -np.mean(z[np.arange(len(y)), y] - np.log(np.exp(z).sum(axis=1)))
        if nll < best:
            best_t, best = float(t), nll
    return best_t


def _training_set(data: LandmarkSet, keep: np.ndarray, cfg: TrainConfig,
                  rng: np.random.Generator):
    """(rows, loss weights, small-rotation flags, inverted flags) of the training rows `keep`,
    with the hard negatives and the turned thumbs up added (see module)."""
    tr = data.subset(keep)
    neg_cfg = NegativeConfig(transitions_per_person=cfg.transitions_per_person,
                             partials=cfg.partials)
    tr = LandmarkSet.concat([tr, hard_negatives(tr, neg_cfg, rng)])
    w = sample_weights(tr, cfg.webcam_weight)
    w *= np.select([tr.source == RELAXED_FILE, tr.source == TRANSITION_SOURCE,
                    tr.source == PARTIAL_SOURCE],
                   [cfg.relaxed_weight, cfg.transition_weight, cfg.partial_weight], 1.0)
    small_rot = np.isin(tr.labels, cfg.orientation_bound) | np.isin(tr.orig_label,
                                                                    cfg.orientation_bound_orig)
    small_rot &= ~np.isin(tr.source, cfg.free_rotation_sources)
    inverted = np.zeros(len(tr), dtype=bool)
    if cfg.inverted_negatives:
        # an upside-down thumbs up is a thumbs down, a `none`: teach it with turned copies
        src = np.isin(tr.labels, cfg.inverted_negatives)
        neg = tr.subset(src)
        neg = LandmarkSet(neg.points, np.full(len(neg), "none"), neg.source, neg.group,
                          neg.split, neg.aspect_known, neg.orig_label)
        tr = LandmarkSet.concat([tr, neg])
        w = np.concatenate([w, w[src]])
        small_rot = np.concatenate([small_rot, np.zeros(len(neg), dtype=bool)])
        inverted = np.concatenate([inverted, np.ones(len(neg), dtype=bool)])
    return tr, w / w.mean(), small_rot, inverted


def _fit(tr: LandmarkSet, w: np.ndarray, small_rot: np.ndarray, inverted: np.ndarray,
         cfg: TrainConfig, rng: np.random.Generator, log=None) -> GestureNet:
    y_tr = torch.from_numpy(tr.label_idx())
    w_tr = torch.from_numpy(w).float()
    f0 = features_from_points(tr.points)
    net = GestureNet(hidden=cfg.hidden, dropout=cfg.dropout)
    net.mean.copy_(torch.from_numpy(f0.mean(axis=0)))
    net.std.copy_(torch.from_numpy(f0.std(axis=0) + 1e-3))
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    steps = cfg.epochs * int(np.ceil(len(tr) / cfg.batch_size))
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=cfg.lr, total_steps=steps)
    loss_fn = nn.CrossEntropyLoss(reduction="none", label_smoothing=cfg.label_smoothing)
    t0 = time.perf_counter()
    for epoch in range(cfg.epochs):
        aug = augment(tr.points, tr.aspect_known, cfg, rng, small_rot, inverted)
        x = torch.from_numpy(features_from_points(aug))
        perm = torch.from_numpy(rng.permutation(len(tr)))
        net.train()
        total = 0.0
        for i in range(0, len(tr), cfg.batch_size):
            b = perm[i:i + cfg.batch_size]
            loss = (loss_fn(net(x[b]), y_tr[b]) * w_tr[b]).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss.detach()) * len(b)
        if log is not None and (epoch % 10 == 9 or epoch == cfg.epochs - 1):
            log(f"epoch {epoch + 1}/{cfg.epochs} loss {total / len(tr):.4f} "
                f"({time.perf_counter() - t0:.0f} s)")
    return net.eval()


def train(data: LandmarkSet, val: np.ndarray, cfg: TrainConfig, log=None,
          exclude: np.ndarray | None = None) -> tuple[GestureClassifier, dict]:
    """Train on the rows neither in `val` nor in `exclude` (held-out test rows), calibrate the
    temperature and the reject thresholds and measure on the `val` rows. Returns (classifier,
    metrics)."""
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    data = relabelled(data, cfg.relabel_orig)
    keep = ~val if exclude is None else ~val & ~exclude
    n_real = int(keep.sum())
    if cfg.drop_disputed:
        keep &= ~disputed_rows(data.points, data.labels, data.orig_label)
    t0 = time.perf_counter()
    tr, w, small_rot, inverted = _training_set(data, keep, cfg, rng)
    net = _fit(tr, w, small_rot, inverted, cfg, rng, log)
    clf = GestureClassifier(net, 1.0)
    va = data.subset(val)
    metrics: dict = {}
    if len(va):
        logits = clf.logits_from_features(features_from_points(va.points))
        clf.temperature = fit_temperature(logits, va.label_idx())
        probs = clf.probs_from_points(va.points)
        clf.reject = fit_thresholds(probs, va.label_idx(), cfg.false_accept_cost,
                                    ceiling=cfg.threshold_ceiling)
        if cfg.relaxed_reject_target > 0:
            clf.reject = raise_to_reject(probs[va.source == RELAXED_FILE], clf.reject,
                                         cfg.relaxed_reject_target, cfg.threshold_ceiling)
        metrics = evaluate_by_source(clf, va)
        metrics["reject_curve"] = fa_miss_curve(probs, va.label_idx(), clf.reject)
    metrics["train_rows"] = int(keep.sum())  # real rows, without the made negatives
    metrics["hard_negatives"] = {str(s): int(np.sum(tr.source == s))
                                 for s in (TRANSITION_SOURCE, PARTIAL_SOURCE)}
    metrics["disputed_rows_left_out"] = n_real - int(keep.sum())
    metrics["val_rows"] = len(va)
    metrics["train_seconds"] = round(time.perf_counter() - t0, 1)
    return clf, metrics


def evaluate_by_source(clf: GestureClassifier, data: LandmarkSet) -> dict:
    """Accuracy (of the decision after the reject rule) overall, per source file, per webcam
    author; each also on the undisputed rows only (`accuracy_undisputed`, see
    gesture.label_audit); false-accept and miss rates (`gesture.reject.accept_rates`)."""
    pred = clf.predict_points(data.points)
    ok = pred == data.label_idx()
    fair = ~disputed_rows(data.points, data.labels, data.orig_label)

    def cell(m: np.ndarray) -> dict:
        return {"accuracy": float(ok[m].mean()), "n": int(m.sum()),
                "accuracy_undisputed": float(ok[m & fair].mean()) if (m & fair).any() else None,
                "n_disputed": int((m & ~fair).sum())}

    out: dict = {**cell(np.ones(len(ok), dtype=bool)), "per_source": {}, "per_author": {},
                 **accept_rates(pred, data.label_idx())}
    for src in np.unique(data.source):
        out["per_source"][str(src)] = cell(data.source == src)
    kz = data.source == WEBCAM_FILE
    for a in np.unique(data.group[kz]):
        out["per_author"][str(a)] = cell(kz & (data.group == a))
    return out


def error_counts(y: np.ndarray, pred: np.ndarray) -> dict[str, int]:
    """{"true->predicted": count} of the wrong rows of label indices `y` vs `pred`."""
    pairs = [f"{CLASSES[a]}->{CLASSES[b]}" for a, b in zip(y, pred, strict=True) if a != b]
    keys, counts = np.unique(np.array(pairs, dtype=str), return_counts=True)
    return {str(k): int(c) for k, c in zip(keys, counts, strict=True)}
