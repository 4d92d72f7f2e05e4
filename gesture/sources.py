"""Frame sources (webcam, video file, images) and the JSON-lines hand recording (write, replay).

Every source is an iterable of `Frame` and a context manager. Timestamps `t_s` are seconds:
a camera stamps frames with the injected clock (default `time.monotonic`), a video with its own
position (CAP_PROP_POS_MSEC, else index / fps), images with their index (1 s apart).

Recording format (one JSON object per line, one line per processed frame, also frames without
a hand, so that replay sees hand loss):
    {"t_s": 12.033, "frame": 361, "hands": [HandLandmarks.to_json(), ...]}
HandLandmarks JSON: t_s, image_size_px [w, h], handedness, score, landmarks_norm [[x, y, z]*21]
(z null when unknown), world_landmarks_m [[x, y, z]*21] or null.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np

from gesture.errors import LandmarkError, SourceError
from gesture.hand import HandLandmarks

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".webp", ".tif", ".tiff")


@dataclass(frozen=True, eq=False)
class Frame:
    """One BGR uint8 image (H, W, 3) with its timestamp (s) and index in its source."""

    image_bgr: np.ndarray
    t_s: float
    index: int
    name: str


class CameraSource:
    """A webcam by OpenCV device index. Raises SourceError if it cannot be opened."""

    def __init__(self, index: int, width_px: int | None = 640, height_px: int | None = 480,
                 clock: Callable[[], float] = time.monotonic) -> None:
        import cv2

        self._cap = cv2.VideoCapture(int(index))
        if not self._cap.isOpened():
            self._cap.release()
            raise SourceError(f"camera index {index} cannot be opened (no such device?)")
        if width_px:
            self._cap.set(cv2.CAP_PROP_FRAME_WIDTH, width_px)
        if height_px:
            self._cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height_px)
        self._clock = clock
        self.name = f"camera:{index}"

    def __iter__(self) -> Iterator[Frame]:
        i = 0
        while True:
            ok, img = self._cap.read()
            if not ok:
                return
            yield Frame(img, self._clock(), i, self.name)
            i += 1

    def close(self) -> None:
        self._cap.release()

    def __enter__(self) -> CameraSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class VideoSource:
    """A video file, frames timestamped by the video's own clock."""

    def __init__(self, path: str | Path) -> None:
        import cv2

        self.path = Path(path)
        if not self.path.is_file():
            raise SourceError(f"video file not found: {self.path}")
        self._cap = cv2.VideoCapture(str(self.path))
        if not self._cap.isOpened():
            self._cap.release()
            raise SourceError(f"video file cannot be decoded: {self.path}")
        self._fps = self._cap.get(cv2.CAP_PROP_FPS) or 30.0
        self.name = str(self.path)

    def __iter__(self) -> Iterator[Frame]:
        import cv2

        i = 0
        while True:
            ok, img = self._cap.read()
            if not ok:
                if i == 0:
                    raise SourceError(f"video file has no readable frames: {self.path}")
                return
            pos_ms = self._cap.get(cv2.CAP_PROP_POS_MSEC)
            t_s = pos_ms / 1000.0 if pos_ms > 0 or i == 0 else i / self._fps
            yield Frame(img, t_s, i, self.name)
            i += 1

    def close(self) -> None:
        self._cap.release()

    def __enter__(self) -> VideoSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_image(path: str | Path) -> np.ndarray:
    """A BGR uint8 image; SourceError if missing or not decodable."""
    import cv2

    path = Path(path)
    if not path.is_file():
        raise SourceError(f"image not found: {path}")
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise SourceError(f"image cannot be decoded: {path}")
    return img


class ImageSource:
    """Image files, or all images of a folder (sorted by name); t_s = index (s)."""

    def __init__(self, paths: Iterable[str | Path]) -> None:
        files: list[Path] = []
        for p in map(Path, paths):
            if p.is_dir():
                files.extend(sorted(q for q in p.iterdir() if q.suffix.lower() in IMAGE_SUFFIXES))
            else:
                files.append(p)
        if not files:
            raise SourceError("no images given (or the folder holds none)")
        self.paths = files
        self.name = "images"

    def __iter__(self) -> Iterator[Frame]:
        for i, p in enumerate(self.paths):
            yield Frame(read_image(p), float(i), i, str(p))

    def close(self) -> None:
        pass

    def __enter__(self) -> ImageSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_source(spec: str, clock: Callable[[], float] = time.monotonic):
    """'0', '1', ... -> camera; a folder or image file -> ImageSource; otherwise a video file."""
    if spec.isdigit():
        return CameraSource(int(spec), clock=clock)
    p = Path(spec)
    if p.is_dir() or p.suffix.lower() in IMAGE_SUFFIXES:
        return ImageSource([p])
    return VideoSource(p)


class RecordingWriter:
    """Writes the JSON-lines hand recording (see module docstring)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self._f: TextIO = open(self.path, "w")  # noqa: SIM115 - closed in close()
        except OSError as exc:
            raise SourceError(f"cannot write recording {self.path}: {exc.strerror}") from exc
        self._n = 0

    def write(self, t_s: float, hands: list[HandLandmarks], frame: int | None = None) -> None:
        rec = {"t_s": float(t_s), "frame": self._n if frame is None else int(frame),
               "hands": [h.to_json() for h in hands]}
        self._f.write(json.dumps(rec, separators=(",", ":")) + "\n")
        self._n += 1

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_recording(path: str | Path) -> Iterator[tuple[float, list[HandLandmarks]]]:
    """Replays a recording: (t_s, hands) per recorded frame, in file order.

    The whole file is read and checked before the first frame is returned (a recording is a few
    MB), so a bad record anywhere fails before a live loop starts on it: LandmarkError naming
    the file and line for invalid JSON, NaN/Infinity literals (the writer stores an unknown z
    as null), a t_s that is not a finite number or goes backwards, a hand's score outside
    [0, 1] or malformed landmarks.
    """
    path = Path(path)
    try:
        f = open(path, encoding="utf-8")  # noqa: SIM115 - closed by the `with` below
    except OSError as exc:
        raise SourceError(f"cannot open recording {path}: {exc.strerror}") from exc
    frames: list[tuple[float, list[HandLandmarks]]] = []
    with f:
        try:
            for n, line in enumerate(f, start=1):
                if line.strip():
                    frames.append(_record(line, f"{path} line {n}",
                                          frames[-1][0] if frames else -np.inf))
        except UnicodeDecodeError as exc:
            raise LandmarkError(f"{path}: not a UTF-8 text recording (byte {exc.start})") from None
    return iter(frames)


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number")


def _number(v: object, what: str) -> float:
    if not (type(v) is int or type(v) is float) or not np.isfinite(v):
        raise LandmarkError(f"{what} must be a finite number, got {v!r:.40}")
    return float(v)


def _numbers_only(v: object) -> bool:
    """True for None, a number, or (nested) lists of those: no strings or bools posing as
    numbers (numpy would convert "0.5")."""
    if v is None or type(v) is int or type(v) is float:
        return True
    return isinstance(v, list) and all(_numbers_only(x) for x in v)


def _record(line: str, where: str, t_prev_s: float) -> tuple[float, list[HandLandmarks]]:
    """One recorded frame (see the module docstring); LandmarkError prefixed with `where`."""
    try:
        rec = json.loads(line, parse_constant=_no_constant)
        if not isinstance(rec, dict) or not isinstance(rec.get("hands"), list):
            raise LandmarkError("expected an object with a 'hands' list")
        t_s = _number(rec.get("t_s"), "t_s")
        if t_s < t_prev_s:
            raise LandmarkError(f"t_s goes backwards ({t_prev_s:g} s -> {t_s:g} s)")
        for h in rec["hands"]:
            if not isinstance(h, dict):
                raise LandmarkError("a hand must be an object")
            _number(h.get("t_s"), "hand t_s")
            if not 0.0 <= _number(h.get("score", 1.0), "hand score") <= 1.0:
                raise LandmarkError(f"hand score must be in [0, 1], got {h['score']!r}")
            for key in ("landmarks_norm", "world_landmarks_m", "image_size_px"):
                if not _numbers_only(h.get(key)):
                    raise LandmarkError(f"hand {key} must hold numbers (z may be null)")
        hands = [HandLandmarks.from_json(h) for h in rec["hands"]]
    except (LandmarkError, ValueError, TypeError, RecursionError) as exc:
        raise LandmarkError(f"{where}: bad recording record ({exc})") from None
    return t_s, hands


def record(frames: Iterable[Frame], tracker, writer: RecordingWriter,
           max_frames: int | None = None) -> int:
    """Tracks every frame of `frames` and writes the hands; returns the number of frames."""
    n = 0
    for fr in frames:
        writer.write(fr.t_s, tracker.process(fr.image_bgr, fr.t_s), fr.index)
        n += 1
        if max_frames is not None and n >= max_frames:
            break
    return n
