"""Readers for labelled landmark CSVs in the layouts of `../shared/data/gestures` (see its README).

Every reader returns a `LandmarkSet` whose `points` are (N, 21, 3) in *isotropic* image units
(proportional to pixels on both axes, v down; z NaN where the file has none), which is what
`gesture.features` expects. The layouts, recognized from the header:

- with `img_w`, `img_h` (hagrid512_landmarks_trainval): normalized x, y, z -> x*w, y*h, z*w;
- with `z0` but no image size (hagrid_landmarks_train): the aspect ratio is unknown; rows are
  scaled as the common 512x683 portrait HaGRID frame and flagged `aspect_known=False` (training
  augments their aspect ratio);
- with `z0` columns that are empty (hagrid_no_gesture_train: HaGRIDv2's 2-D auto-annotation):
  normalized x, y of an unknown image size, scaled as the HaGRID-512 frame like the row above,
  z NaN, `aspect_known=False`;
- without `z0` (kazuhito_format_keypoints): 2-D wrist-relative rows of a mirrored webcam frame,
  already isotropic; z is NaN. Mirroring does not matter (features canonicalize chirality).

Labels come from `label8`; empty or `none...` (e.g. "none(fist)") is the negative class `none`.
Groups (for person-disjoint splits): `user_id` where present, else `author`, else the file name.
"""

from __future__ import annotations

import csv
import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gesture.errors import LandmarkError, SourceError

CLASSES: tuple[str, ...] = ("none", "one", "two", "three", "four", "five", "okay", "rock",
                            "thumbs up")
ASSUMED_HAGRID_SIZE_PX = (512, 683)  # width, height of the usual HaGRID-512 portrait frame
DATA_FILES = ("hagrid_landmarks_train.csv", "hagrid512_landmarks_trainval.csv",
              "kazuhito_format_keypoints.csv", "hagrid_no_gesture_train.csv")
RELAXED_FILE = "hagrid_no_gesture_train.csv"  # HaGRIDv2 `no_gesture`: relaxed hands, 2-D only


@dataclass(frozen=True, eq=False)
class LandmarkSet:
    """Labelled hands. points: (N, 21, 3) isotropic image units, v down, z NaN if unknown."""

    points: np.ndarray
    labels: np.ndarray        # (N,) str, members of CLASSES
    source: np.ndarray        # (N,) str, file name
    group: np.ndarray         # (N,) str, person / author / user id ("" if unknown)
    split: np.ndarray         # (N,) str, the file's own split column ("" if none)
    aspect_known: np.ndarray  # (N,) bool
    orig_label: np.ndarray    # (N,) str, the source's own label

    def __len__(self) -> int:
        return int(self.labels.shape[0])

    def label_idx(self) -> np.ndarray:
        lookup = {c: i for i, c in enumerate(CLASSES)}
        return np.array([lookup[s] for s in self.labels], dtype=np.int64)

    def subset(self, mask: np.ndarray) -> LandmarkSet:
        return LandmarkSet(*(getattr(self, f)[mask] for f in (
            "points", "labels", "source", "group", "split", "aspect_known", "orig_label")))

    @staticmethod
    def concat(sets: Sequence[LandmarkSet]) -> LandmarkSet:
        fields = ("points", "labels", "source", "group", "split", "aspect_known", "orig_label")
        return LandmarkSet(*(np.concatenate([getattr(s, f) for s in sets]) for f in fields))


def normalize_label(raw: str, where: str) -> str:
    lab = raw.strip().lower()
    if lab == "" or lab.startswith("none"):
        return "none"
    if lab == "thumbs_up":
        lab = "thumbs up"
    if lab not in CLASSES:
        raise LandmarkError(f"{where}: unknown label8 {raw!r} (expected one of {list(CLASSES)})")
    return lab


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def read_landmark_csv(path: str | Path) -> LandmarkSet:
    """Read one CSV in any of the shared layouts (see module docstring).

    LandmarkError names the file and line for anything malformed: not UTF-8 text (a binary
    file), a broken CSV record (NUL byte, unterminated quote, oversized field), a missing
    column, a non-numeric or non-finite landmark (x, y and, where the file has them, z), a
    non-positive image size, an unknown label.
    """
    path = Path(path)
    try:
        f = open(path, newline="", encoding="utf-8")  # noqa: SIM115 - closed by the `with` below
    except OSError as exc:
        raise SourceError(f"cannot open landmark CSV {path}: {exc.strerror}") from exc
    with f:
        reader = csv.DictReader(f)
        try:
            return _read_rows(reader, path)
        except UnicodeDecodeError as exc:
            raise LandmarkError(f"{path}: not a UTF-8 text CSV (byte {exc.start}: "
                                f"{exc.reason})") from None
        except csv.Error as exc:
            raise LandmarkError(f"{path.name} line {reader.line_num}: malformed CSV "
                                f"({exc})") from None


def _read_rows(reader: csv.DictReader, path: Path) -> LandmarkSet:
    header = reader.fieldnames or []
    cols = set(header)
    need = ["label8"] + [f"{a}{i}" for i in range(21) for a in "xy"]
    missing = [c for c in need if c not in cols]
    if missing:
        raise LandmarkError(f"{path}: missing column(s) {missing[:6]}"
                            f"{' ...' if len(missing) > 6 else ''}; "
                            "need label8, x0,y0[,z0] .. x20,y20[,z20]")
    has_z = all(f"z{i}" in cols for i in range(21))
    has_size = "img_w" in cols and "img_h" in cols
    pts, labels, groups, splits, origs = [], [], [], [], []
    for rown, row in enumerate(reader, start=2):
        where = f"{path.name} line {rown}"
        pts.append(_row_points(row, has_z, has_size, where))
        labels.append(normalize_label(row.get("label8") or "", where))
        groups.append(row.get("user_id") or row.get("author") or "")
        splits.append(row.get("hagrid_split") or "")
        origs.append(row.get("hagrid_class") or row.get("hagrid_label")
                     or row.get("orig_label") or "")
    n = len(labels)
    if n == 0:
        raise LandmarkError(f"{path}: no data rows")
    return LandmarkSet(
        points=np.array(pts, dtype=np.float64).reshape(n, 21, 3),
        labels=np.array(labels), source=np.array([path.name] * n),
        group=np.array(groups), split=np.array(splits),
        aspect_known=np.full(n, has_size or not has_z), orig_label=np.array(origs))


_XCOLS = tuple(f"x{i}" for i in range(21))
_YCOLS = tuple(f"y{i}" for i in range(21))
_ZCOLS = tuple(f"z{i}" for i in range(21))


def _row_points(row: dict, has_z: bool, has_size: bool, where: str) -> np.ndarray:
    """(21, 3) isotropic image units of one CSV row (see the module docstring)."""
    try:
        x = np.array([float(row[c]) for c in _XCOLS])
        y = np.array([float(row[c]) for c in _YCOLS])
        zs = [row[c] for c in _ZCOLS] if has_z else []
        if has_z and all((v or "").strip() == "" for v in zs):
            zs = []  # a 2-D row of a file with z columns (hagrid_no_gesture_train)
        z = np.array([float(v) for v in zs]) if zs else np.full(21, np.nan)
        if has_size:
            w_px, h_px = float(row["img_w"]), float(row["img_h"])
        elif has_z:
            w_px, h_px = ASSUMED_HAGRID_SIZE_PX
        else:
            w_px = h_px = 1.0
    except (TypeError, ValueError) as exc:
        raise LandmarkError(f"{where}: non-numeric landmark value ({exc})") from exc
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))
            and (not zs or np.all(np.isfinite(z)))):
        raise LandmarkError(f"{where}: NaN/inf landmark value")
    if not (0 < w_px < np.inf and 0 < h_px < np.inf):
        raise LandmarkError(f"{where}: img_w, img_h must be positive, got {w_px:g}, {h_px:g}")
    return np.stack([x * w_px, y * h_px, z * w_px], axis=1)


def read_shared_data(folder: str | Path) -> tuple[LandmarkSet, dict[str, str]]:
    """All shared CSVs (`DATA_FILES`) of `folder` concatenated, and {file name: sha256}."""
    folder = Path(folder)
    sets, hashes = [], {}
    for name in DATA_FILES:
        p = folder / name
        if not p.is_file():
            raise SourceError(f"training data file missing: {p}")
        sets.append(read_landmark_csv(p))
        hashes[name] = sha256_file(p)
    return LandmarkSet.concat(sets), hashes
