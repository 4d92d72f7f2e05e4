"""The project's hand-pose synthesizer: 21-landmark hands for each gesture, from hand kinematics.

A virtual operator for the demo and the tests. Each hand is built as a kinematic chain, not
sampled from data:

- a palm with the four finger MCP joints and the thumb's CMC joint at fixed places (adult hand
  proportions, metres, scaled per person);
- each finger: three bones (proximal, middle, distal) with flexion at MCP, PIP and DIP and a splay
  (abduction) at the MCP; the thumb: three bones with per-bone azimuth/elevation;
- a gesture is a set of joint angles (e.g. "one": index straight, the others curled, the thumb
  across them); "okay" closes the thumb onto the index tip;
- per-hand variation: hand size, every joint angle (a few degrees), the hand's roll/yaw/pitch;
- over time: physiological tremor (8–12 Hz, sub-millimetre), a slow postural sway of the whole
  hand (0.2–0.6 Hz, millimetres) and tracker jitter per landmark, all from a seeded Generator;
- a pinhole camera (horizontal field of view, image size, optional selfie mirroring) projects the
  hand to MediaPipe's normalized image coordinates, z being relative depth in the scale of x with
  the wrist at 0 and negative toward the camera, as MediaPipe reports it.

Hand frame (metres): origin at the wrist, +y from the wrist toward the middle finger, +x toward the
thumb of a right hand, +z out of the palm (the palm faces the camera by default).

The tip of the index finger (landmark 8) is the anchor: `hand(...)` places it at a pixel, which is
how the pen moves along a path. Whether these hands look real enough is checked against the real
trained classifier and against the real recorded hands in the shared data
(tests/gesture/test_synthetic_hands.py).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from gesture.errors import ConfigError
from gesture.hand import HandLandmarks

GESTURES = ("one", "two", "three", "four", "five", "okay", "rock", "thumbs up", "none")

# Palm joints (hand frame, metres) of an average adult right hand.
_WRIST = np.zeros(3)
_THUMB_CMC = np.array([0.027, 0.028, 0.005])
_MCP = {  # finger -> MCP position
    "index": np.array([0.024, 0.086, 0.0]),
    "middle": np.array([0.002, 0.090, 0.0]),
    "ring": np.array([-0.018, 0.084, 0.0]),
    "pinky": np.array([-0.035, 0.073, 0.0]),
}
_BONES_M = {  # proximal, middle, distal phalanx lengths
    "index": (0.042, 0.025, 0.021),
    "middle": (0.046, 0.029, 0.022),
    "ring": (0.043, 0.027, 0.022),
    "pinky": (0.034, 0.020, 0.019),
    "thumb": (0.042, 0.033, 0.028),
}
_REST_SPLAY_DEG = {"index": 6.0, "middle": 0.0, "ring": -6.0, "pinky": -14.0}
_FINGERS = ("index", "middle", "ring", "pinky")
# MediaPipe order: landmark index of each finger's MCP..tip
_FINGER_LM = {"index": 5, "middle": 9, "ring": 13, "pinky": 17}


@dataclass(frozen=True)
class FingerPose:
    """Flexion at MCP, PIP, DIP (degrees, toward the palm) and extra splay at the MCP (degrees)."""

    mcp_deg: float
    pip_deg: float
    dip_deg: float
    splay_deg: float = 0.0


@dataclass(frozen=True)
class ThumbPose:
    """Per-bone direction: azimuth from +y toward +x, elevation out of the palm (degrees)."""

    az_deg: tuple[float, float, float]
    el_deg: tuple[float, float, float]


STRAIGHT = FingerPose(4.0, 6.0, 4.0)
CURLED = FingerPose(85.0, 100.0, 55.0)
THUMB_OPEN = ThumbPose((48.0, 42.0, 36.0), (22.0, 14.0, 8.0))
THUMB_ACROSS = ThumbPose((12.0, -45.0, -80.0), (40.0, 35.0, 15.0))
THUMB_UP = ThumbPose((75.0, 65.0, 55.0), (15.0, 8.0, 0.0))


@dataclass(frozen=True)
class HandPose:
    """Joint angles of one hand pose; `pinch` closes the thumb tip onto the index tip ("okay")."""

    fingers: dict[str, FingerPose]
    thumb: ThumbPose
    pinch: bool = False
    roll_deg: float = 0.0
    """The hand's usual in-plane rotation for this gesture (e.g. thumbs up is held sideways)."""
    yaw_deg: float = 0.0
    """Rotation about the hand's long axis (0: palm faces the camera, 90: seen side-on)."""


def _pose(fingers: dict[str, FingerPose], thumb: ThumbPose, **kw: float | bool) -> HandPose:
    return HandPose(fingers=fingers, thumb=thumb, **kw)  # type: ignore[arg-type]


_S, _C = STRAIGHT, CURLED
POSES: dict[str, HandPose] = {
    "one": _pose({"index": _S, **{f: FingerPose(75.0, 95.0, 50.0) for f in
                                  ("middle", "ring", "pinky")}}, THUMB_ACROSS, yaw_deg=15.0),
    "two": _pose({"index": replace(_S, splay_deg=8), "middle": replace(_S, splay_deg=-6),
                  "ring": _C, "pinky": _C}, THUMB_ACROSS),
    "three": _pose({"index": replace(_S, splay_deg=6), "middle": _S,
                    "ring": replace(_S, splay_deg=-6), "pinky": _C}, THUMB_ACROSS),
    "four": _pose({"index": replace(_S, splay_deg=5), "middle": _S,
                   "ring": replace(_S, splay_deg=-4), "pinky": replace(_S, splay_deg=-8)},
                  THUMB_ACROSS),
    "five": _pose({"index": replace(_S, splay_deg=10), "middle": replace(_S, splay_deg=2),
                   "ring": replace(_S, splay_deg=-7), "pinky": replace(_S, splay_deg=-16)},
                  THUMB_OPEN),
    "okay": _pose({"index": FingerPose(35.0, 55.0, 35.0), "middle": replace(_S, splay_deg=2),
                   "ring": replace(_S, splay_deg=-5), "pinky": replace(_S, splay_deg=-12)},
                  THUMB_OPEN, pinch=True),
    "rock": _pose({"index": replace(_S, splay_deg=8), "middle": _C, "ring": _C,
                   "pinky": replace(_S, splay_deg=-14)}, THUMB_ACROSS),
    "thumbs up": _pose({f: FingerPose(70.0, 100.0, 50.0) for f in _FINGERS}, THUMB_UP,
                       roll_deg=90.0, yaw_deg=-20.0),
}
# "none": poses that are none of the eight (a fist, "call", a relaxed half-closed hand).
NONE_POSES: tuple[HandPose, ...] = (
    _pose({f: _C for f in _FINGERS}, THUMB_ACROSS),
    _pose({"index": _C, "middle": _C, "ring": _C, "pinky": replace(_S, splay_deg=-20)},
          THUMB_OPEN),
    _pose({f: FingerPose(50.0, 60.0, 30.0) for f in _FINGERS},
          ThumbPose((30.0, 10.0, -10.0), (35.0, 30.0, 20.0))),
)


def _unit(az_deg: float, el_deg: float) -> np.ndarray:
    az, el = np.radians(az_deg), np.radians(el_deg)
    return np.array([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])


def pose_points_m(pose: HandPose, scale: float = 1.0) -> np.ndarray:
    """(21, 3) landmarks of `pose` in the hand frame (metres), MediaPipe's order."""
    p = np.zeros((21, 3))
    p[0] = _WRIST
    for name in _FINGERS:
        fp = pose.fingers[name]
        base = _MCP[name]
        splay = np.radians(_REST_SPLAY_DEG[name] + fp.splay_deg)
        d = np.array([np.sin(splay), np.cos(splay), 0.0])  # positive splay: toward the thumb
        n = np.array([0.0, 0.0, 1.0])
        k = _FINGER_LM[name]
        p[k] = base
        theta = 0.0
        pos = base.copy()
        for j, (bone, flex) in enumerate(zip(_BONES_M[name], (fp.mcp_deg, fp.pip_deg, fp.dip_deg),
                                             strict=True)):
            theta += np.radians(flex)
            pos = pos + bone * (np.cos(theta) * d + np.sin(theta) * n)
            p[k + 1 + j] = pos
    p[1] = _THUMB_CMC
    pos = _THUMB_CMC.copy()
    for j, bone in enumerate(_BONES_M["thumb"]):
        pos = pos + bone * _unit(pose.thumb.az_deg[j], pose.thumb.el_deg[j])
        p[2 + j] = pos
    if pose.pinch:
        # close the thumb onto the index tip: keep the CMC, bow the chain toward the tip
        tip = p[8] + np.array([0.004, -0.004, 0.006])
        cmc = p[1]
        span = tip - cmc
        bow = np.array([0.012, -0.006, 0.010])
        for j, f in enumerate((0.40, 0.72)):
            p[2 + j] = cmc + f * span + bow * np.sin(np.pi * f)
        p[4] = tip
    return p * scale


def _rot(roll_deg: float, yaw_deg: float, pitch_deg: float) -> np.ndarray:
    """Hand frame -> camera-aligned frame (x right, y up, z toward the camera)."""
    r, y, p = np.radians([roll_deg, yaw_deg, pitch_deg])
    rz = np.array([[np.cos(r), -np.sin(r), 0], [np.sin(r), np.cos(r), 0], [0, 0, 1]])
    ry = np.array([[np.cos(y), 0, np.sin(y)], [0, 1, 0], [-np.sin(y), 0, np.cos(y)]])
    rx = np.array([[1, 0, 0], [0, np.cos(p), -np.sin(p)], [0, np.sin(p), np.cos(p)]])
    return rz @ rx @ ry


@dataclass(frozen=True)
class SynthConfig:
    """Camera and human variability of the synthesizer.

    image_size_px: (width, height). hfov_deg: horizontal field of view of the pinhole camera.
    mirrored: the image is a selfie view (what a webcam preview shows; MediaPipe's legacy default).
    handedness: the operator's hand as they own it ("Right"/"Left").
    angle_jitter_deg: per-hand standard deviation of every joint angle.
    tremor_m: amplitude of the 8–12 Hz physiological tremor of the fingertip.
    sway_m: amplitude of the slow postural sway of the whole hand.
    tracker_noise_m: per-landmark, per-frame noise like MediaPipe's jitter.
    """

    image_size_px: tuple[int, int] = (640, 480)
    hfov_deg: float = 60.0
    mirrored: bool = True
    handedness: str = "Right"
    hand_scale: float = 1.0
    angle_jitter_deg: float = 4.0
    tremor_m: float = 0.0006
    sway_m: float = 0.003
    tracker_noise_m: float = 0.0008

    def __post_init__(self) -> None:
        w, h = self.image_size_px
        if w <= 0 or h <= 0:
            raise ConfigError(f"image_size_px must be positive, got {self.image_size_px}")
        if not 10.0 <= self.hfov_deg <= 170.0:
            raise ConfigError(f"hfov_deg must be in [10, 170], got {self.hfov_deg}")
        if self.handedness not in ("Left", "Right"):
            raise ConfigError(f"handedness must be 'Left' or 'Right', got {self.handedness!r}")
        for name in ("hand_scale",):
            if getattr(self, name) <= 0:
                raise ConfigError(f"{name} must be > 0")
        for name in ("angle_jitter_deg", "tremor_m", "sway_m", "tracker_noise_m"):
            if getattr(self, name) < 0:
                raise ConfigError(f"{name} must be >= 0")

    @property
    def focal_px(self) -> float:
        return (self.image_size_px[0] / 2) / np.tan(np.radians(self.hfov_deg) / 2)


class HandSynthesizer:
    """Synthesizes one operator's hand over time (a person: fixed size, own tremor phases).

    rng: seeded numpy Generator (all randomness comes from it).
    """

    def __init__(self, rng: np.random.Generator, config: SynthConfig | None = None) -> None:
        self.cfg = config or SynthConfig()
        self.rng = rng
        self.person_scale = self.cfg.hand_scale * float(rng.uniform(0.92, 1.08))
        self._tremor_hz = rng.uniform(8.0, 12.0, size=3)
        self._tremor_phase = rng.uniform(0, 2 * np.pi, size=3)
        self._sway_hz = rng.uniform(0.2, 0.6, size=3)
        self._sway_phase = rng.uniform(0, 2 * np.pi, size=3)
        self._held: tuple[str, HandPose] | None = None

    def pose_for(self, gesture: str, new_instance: bool = True) -> HandPose:
        """The gesture's joint angles with this person's variation. Held gestures keep theirs."""
        if gesture not in GESTURES:
            raise ConfigError(f"unknown gesture {gesture!r}; known: {', '.join(GESTURES)}")
        if not new_instance and self._held is not None and self._held[0] == gesture:
            return self._held[1]
        base = POSES[gesture] if gesture != "none" else NONE_POSES[
            int(self.rng.integers(len(NONE_POSES)))]
        j = self.cfg.angle_jitter_deg
        r = self.rng
        fingers = {
            f: FingerPose(*(max(0.0, a + r.normal(0, j)) for a in (fp.mcp_deg, fp.pip_deg,
                                                                    fp.dip_deg)),
                          splay_deg=fp.splay_deg + r.normal(0, j / 2))
            for f, fp in base.fingers.items()
        }
        thumb = ThumbPose(tuple(a + r.normal(0, j) for a in base.thumb.az_deg),  # type: ignore[arg-type]
                          tuple(a + r.normal(0, j) for a in base.thumb.el_deg))
        pose = replace(base, fingers=fingers, thumb=thumb,
                       roll_deg=base.roll_deg + r.normal(0, 8.0),
                       yaw_deg=base.yaw_deg + r.normal(0, 8.0))
        self._held = (gesture, pose)
        return pose

    def hand(self, gesture: str, anchor_px: tuple[float, float], depth_m: float, t_s: float,
             *, hold: bool = True, anchor: int = 8) -> HandLandmarks:
        """One frame: `gesture` with landmark `anchor` (default the index tip) at `anchor_px`.

        depth_m: distance of the hand from the camera. hold: keep the joint angles of the previous
        frame if it showed the same gesture (a held pose does not re-randomize every frame).
        """
        if not np.isfinite(depth_m) or depth_m <= 0.1:
            raise ConfigError(f"depth_m must be > 0.1 m, got {depth_m}")
        pose = self.pose_for(gesture, new_instance=not hold)
        cfg = self.cfg
        pts = pose_points_m(pose, self.person_scale)
        if cfg.handedness == "Left":
            pts[:, 0] *= -1.0
        pts = pts @ _rot(pose.roll_deg, pose.yaw_deg, 10.0).T
        ref = pts[anchor].copy()  # the noise-free anchor goes to anchor_px; noise moves the pen
        # tremor moves the fingers (more at the tips), sway the whole hand
        t = float(t_s)
        tremor = cfg.tremor_m * np.sin(2 * np.pi * self._tremor_hz * t + self._tremor_phase)
        sway = cfg.sway_m * np.sin(2 * np.pi * self._sway_hz * t + self._sway_phase)
        reach = np.linalg.norm(pts - pts[0], axis=1, keepdims=True) / 0.18
        pts = pts + reach * tremor + sway
        pts = pts + self.rng.normal(0, cfg.tracker_noise_m, size=pts.shape)
        # place: the anchor at the requested pixel and depth (the camera looks along -z)
        f = cfg.focal_px
        w, h = cfg.image_size_px
        z_cam = depth_m - (pts[:, 2] - ref[2])  # distance of each landmark
        x_img = pts[:, 0] - ref[0]
        y_img = pts[:, 1] - ref[1]
        # A camera facing the operator sees the thumb side (+x) of a right hand held palm-forward
        # on the image's right; a selfie (mirrored) view shows it on the left.
        sign = -1.0 if cfg.mirrored else 1.0
        u = anchor_px[0] + sign * f * x_img / z_cam
        v = anchor_px[1] - f * y_img / z_cam
        z_norm = -(pts[:, 2] - pts[0, 2]) * f / depth_m / w
        lm = np.stack([u / w, v / h, z_norm], axis=1)
        return HandLandmarks(landmarks_norm=lm, world_landmarks_m=None,
                             handedness=cfg.handedness, score=0.97, t_s=t,
                             image_size_px=(w, h))

    def palm_width_px(self, depth_m: float) -> float:
        """Index-MCP to pinky-MCP distance in the image at `depth_m` (palm facing the camera)."""
        d = np.linalg.norm(_MCP["index"] - _MCP["pinky"]) * self.person_scale
        return float(d * self.cfg.focal_px / depth_m)
