"""`dronepaint run`'s input: frames from a webcam, a video file or a recorded landmark stream,
mirrored (a webcam always: the selfie view; a video or recording with --mirror), hands tracked
by MediaPipe (recordings carry their hands), paced at their own rate unless --fast, each into the
live loop with its time since the first frame."""

from __future__ import annotations

import asyncio
import time

import numpy as np

from gcs_plugin.errors import UsageError


def _frames(args):
    """(t_s, image or None, hands or None) per frame; hands given only for recordings."""
    from gesture.sources import CameraSource, VideoSource, read_recording

    if args.recording is not None:
        for t, hands in read_recording(args.recording):
            yield t, None, hands
        return
    src = CameraSource(args.camera) if args.camera is not None else VideoSource(args.video)
    with src:
        for fr in src:
            yield fr.t_s, fr.image_bgr, None


def _mirrored(hands):
    from gesture.hand import HandLandmarks

    return [HandLandmarks(
        landmarks_norm=np.column_stack([1.0 - h.landmarks_norm[:, 0], h.landmarks_norm[:, 1:]]),
        world_landmarks_m=h.world_landmarks_m, handedness=h.handedness, score=h.score,
        t_s=h.t_s, image_size_px=h.image_size_px) for h in hands]


class RunInput:
    """The input named by --camera / --video / --recording; its first frame is read at once
    (UsageError when there is none), so its image size is known before the session starts."""

    def __init__(self, args) -> None:
        self.mirror = args.camera is not None or args.mirror
        self.pace = args.camera is None and not args.fast
        self.name = str(args.camera if args.camera is not None else args.video or args.recording)
        self._frames = _frames(args)
        first = next(self._frames, None)
        if first is None:
            raise UsageError("the input has no frames")
        self._first = first
        _, img, hands = first
        if img is not None:
            self.size_px = (img.shape[1], img.shape[0])
        elif hands:
            self.size_px = hands[0].image_size_px
        else:
            self.size_px = (640, 480)
        self.tracker = None
        if args.recording is None:
            from gesture.tracking import MediaPipeHandTracker

            self.tracker = MediaPipeHandTracker(static_image_mode=False)
        self._t0_wall = time.monotonic()

    def start_pacing(self) -> None:
        """Frames are paced from now on (the first frame plays now)."""
        self._t0_wall = time.monotonic()

    async def play(self, loop, model, clock: list[float]) -> None:
        """Every frame, in order, into `loop.frame`; `clock[0]`: the time of the latest frame
        since the first (the session's clock); the console `model` gets a JPEG every 0.1 s."""
        import cv2

        last_jpeg = -1.0
        frame = self._first
        t_first = frame[0]
        while frame is not None:
            t, img, hands = frame
            t_rel = t - t_first
            if self.pace:
                await asyncio.sleep(max(0.0, t_rel - (time.monotonic() - self._t0_wall)))
            clock[0] = t_rel
            if img is not None:
                if self.mirror:
                    img = cv2.flip(img, 1)
                hands = await asyncio.to_thread(self.tracker.process, img, t_rel)
                if t_rel - last_jpeg >= 0.1:
                    ok, jpg = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 70])
                    if ok:
                        model.set_frame(jpg.tobytes())
                        last_jpeg = t_rel
            elif self.mirror and hands:
                hands = _mirrored(hands)
            loop.frame(hands[0] if hands else None, t_rel)
            await asyncio.sleep(0)
            frame = next(self._frames, None)
