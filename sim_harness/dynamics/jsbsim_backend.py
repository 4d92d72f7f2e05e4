"""JSBSim backend: the project's own quadrotor model (sim_harness/models/aircraft/
dronepaint_quad) flown by the same position controller through an attitude controller and a
rotor mixer.

Chain per JSBSim frame (250 Hz): commanded specific thrust vector (NED) and yaw -> desired
attitude (body z axis opposite the thrust, heading from yaw) -> geometric attitude controller
(moments from the rotation error and body rates, gains from the inertia for ~12 rad/s) ->
X-frame mixer -> four rotor thrusts with a first-order motor lag -> JSBSim external forces in
lbf, plus the rotor drag torque as an external moment and a linear drag (1/s, as the point mass
and PX4's SIH) as LOCAL-frame external forces from the velocity relative to the air.

JSBSim's frames: the model's locations are structural (x aft, y right, z up); BODY-frame
directions are body axes (x forward, y right, z down), so rotor thrust is along -z body; LOCAL
is north-east-down. Checked by tests (thrust lifts, front rotors pitch the nose up, right
rotors roll left, drag_n pushes north).
"""

from __future__ import annotations

import math
from pathlib import Path

from sim_harness.errors import DynamicsError
from sim_harness.geodesy import LocalTangentPlane

G_M_S2 = 9.80665
LBF_PER_N = 1.0 / 4.4482216152605
FT = 0.3048
MODEL_ROOT = Path(__file__).resolve().parent.parent / "models"
MODEL_NAME = "dronepaint_quad"

# model constants (must match the XML)
MASS_KG = 1.0
IXX = IYY = 0.012
IZZ = 0.022
ARM_M = 0.12  # rotor offset along body x and y
YAW_K_M = 0.016  # rotor torque per newton of thrust
_REF = (47.0, 8.0)  # JSBSim's own reference point; the state is NED from the start point


def _rot(phi: float, theta: float, psi: float) -> tuple[tuple[float, ...], ...]:
    """Body -> NED rotation matrix (rows) from Euler angles (ZYX)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return (
        (ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp),
        (ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp),
        (-st, sf * ct, cf * ct),
    )


def _desired_axes(b3: tuple[float, float, float], yaw: float) -> tuple[tuple[float, ...], ...]:
    """The desired body -> NED rotation (rows; its columns are the body axes b1, b2, b3).

    b3: the unit body z axis, opposite the thrust; b1 (body x) points towards `yaw` as far as
    b3 allows.
    """
    c1 = (math.cos(yaw), math.sin(yaw), 0.0)
    b2 = (
        b3[1] * c1[2] - b3[2] * c1[1],
        b3[2] * c1[0] - b3[0] * c1[2],
        b3[0] * c1[1] - b3[1] * c1[0],
    )
    nb2 = math.sqrt(b2[0] ** 2 + b2[1] ** 2 + b2[2] ** 2) or 1.0
    b2 = (b2[0] / nb2, b2[1] / nb2, b2[2] / nb2)
    b1 = (
        b2[1] * b3[2] - b2[2] * b3[1],
        b2[2] * b3[0] - b2[0] * b3[2],
        b2[0] * b3[1] - b2[1] * b3[0],
    )
    return ((b1[0], b2[0], b3[0]), (b1[1], b2[1], b3[1]), (b1[2], b2[2], b3[2]))


class JSBSimQuad:
    """A Dynamics backend on JSBSim (see module docstring)."""

    def __init__(
        self,
        *,
        frame_dt_s: float = 0.004,
        motor_tau_s: float = 0.03,
        drag_per_s: float = 1.0,
        att_bandwidth_rad_s: float = 12.0,
        thrust_to_weight: float = 2.0,
    ) -> None:
        try:
            import jsbsim
        except ImportError as exc:  # pragma: no cover - jsbsim is a declared dependency
            raise DynamicsError("the jsbsim backend needs the 'jsbsim' package") from exc
        jsbsim.FGJSBBase().debug_lvl = 0
        try:
            fdm = jsbsim.FGFDMExec(str(MODEL_ROOT), None)
            fdm.set_debug_level(0)
            if not fdm.load_model(MODEL_NAME):
                raise DynamicsError(f"JSBSim could not load {MODEL_NAME} from {MODEL_ROOT}")
        except DynamicsError:
            raise
        except Exception as exc:
            raise DynamicsError(f"JSBSim model {MODEL_NAME} failed to load: {exc}") from exc
        self._fdm = fdm
        self._frame_dt = frame_dt_s
        fdm.set_dt(frame_dt_s)
        fdm["ic/lat-geod-deg"] = _REF[0]
        fdm["ic/long-gc-deg"] = _REF[1]
        fdm["ic/terrain-elevation-ft"] = 0.0
        fdm["ic/h-agl-ft"] = 0.1 / FT
        fdm["ic/psi-true-deg"] = 0.0
        if not fdm.run_ic():
            raise DynamicsError("JSBSim initial conditions failed")
        self._ltp = LocalTangentPlane(_REF[0], _REF[1], 0.0)
        self._motor_tau = motor_tau_s
        self._debt_s = 0.0
        self._drag = drag_per_s
        self._t_max = thrust_to_weight * MASS_KG * G_M_S2 / 4.0
        wn, zeta = att_bandwidth_rad_s, 0.8
        self._kr = (IXX * wn * wn, IYY * wn * wn, IZZ * (0.5 * wn) ** 2)
        self._kw = (IXX * 2 * zeta * wn, IYY * 2 * zeta * wn, IZZ * 2 * zeta * 0.5 * wn)
        self._rotors = [0.0, 0.0, 0.0, 0.0]  # fr, rl, fl, rr (N)
        self._wind = (0.0, 0.0, 0.0)
        self._ground_h_m = 0.0
        # settle on the legs, then define the ground level (d = 0) from the resting CG height
        for _ in range(int(1.0 / frame_dt_s)):
            fdm.run()
        self._ground_h_m = fdm["position/h-agl-ft"] * FT
        self._read_state()

    # ---------------------------------------------------------------- state
    def set_wind(self, wind_ned_m_s: tuple[float, float, float]) -> None:
        self._wind = tuple(float(w) for w in wind_ned_m_s)  # type: ignore[assignment]

    def _read_state(self) -> None:
        f = self._fdm
        n, e, _ = self._ltp.to_ned(f["position/lat-geod-deg"], f["position/long-gc-deg"], 0.0)
        self.pn, self.pe = n, e
        self.pd = -(f["position/h-agl-ft"] * FT - self._ground_h_m)
        self.vn = f["velocities/v-north-fps"] * FT
        self.ve = f["velocities/v-east-fps"] * FT
        self.vd = f["velocities/v-down-fps"] * FT
        self.roll = f["attitude/phi-rad"]
        self.pitch = f["attitude/theta-rad"]
        psi = f["attitude/psi-rad"]
        self.yaw = (psi + math.pi) % (2.0 * math.pi) - math.pi
        self.rollspeed = f["velocities/p-rad_sec"]
        self.pitchspeed = f["velocities/q-rad_sec"]
        self.yawspeed = f["velocities/r-rad_sec"]
        self.on_ground = any(f[f"contact/unit[{i}]/WOW"] > 0.5 for i in range(4))

    # ---------------------------------------------------------------- control
    def _rotor_targets(
        self, thrust_cmd: tuple[float, float, float], yaw_cmd: float, motors_on: bool
    ) -> tuple[float, float, float, float]:
        """Rotor thrusts (N; fr, rl, fl, rr) for the commanded thrust (NED m/s²) and yaw."""
        R = _rot(self.roll, self.pitch, self.yaw)
        fn, fe, fd = thrust_cmd
        mag = math.sqrt(fn * fn + fe * fe + fd * fd)
        if not motors_on or mag < 1e-6:
            return (0.0, 0.0, 0.0, 0.0)
        # desired body axes (NED columns): b3 opposite the thrust, b1 towards the yaw
        Rd = _desired_axes((-fn / mag, -fe / mag, -fd / mag), yaw_cmd)
        # e_R = 0.5 vee(Rd^T R - R^T Rd)
        m = [[sum(Rd[k][i] * R[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
        ex = 0.5 * (m[2][1] - m[1][2])
        ey = 0.5 * (m[0][2] - m[2][0])
        ez = 0.5 * (m[1][0] - m[0][1])
        kr, kw = self._kr, self._kw
        mx = -kr[0] * ex - kw[0] * self.rollspeed
        my = -kr[1] * ey - kw[1] * self.pitchspeed
        mz = -kr[2] * ez - kw[2] * self.yawspeed
        # collective thrust along the current body z axis (PX4 projects the same way)
        cur_b3 = (R[0][2], R[1][2], R[2][2])
        thrust = MASS_KG * max(-(fn * cur_b3[0] + fe * cur_b3[1] + fd * cur_b3[2]), 0.0)
        q, lx, kz = thrust / 4.0, 4.0 * ARM_M, 4.0 * YAW_K_M
        return (
            q - mx / lx + my / lx - mz / kz,  # front right (CCW)
            q + mx / lx - my / lx - mz / kz,  # rear left (CCW)
            q + mx / lx + my / lx + mz / kz,  # front left (CW)
            q - mx / lx - my / lx + mz / kz,  # rear right (CW)
        )

    def _frame(
        self, thrust_cmd: tuple[float, float, float], yaw_cmd: float, motors_on: bool
    ) -> None:
        """One JSBSim frame's forces: rotors lag towards their targets, drag against the air."""
        f = self._fdm
        targets = self._rotor_targets(thrust_cmd, yaw_cmd, motors_on)
        k = 1.0 - math.exp(-self._frame_dt / self._motor_tau)
        rot = self._rotors
        for i in range(4):
            tgt = min(max(targets[i], 0.0), self._t_max)
            rot[i] += k * (tgt - rot[i])
        f["external_reactions/rotor_fr/magnitude"] = rot[0] * LBF_PER_N
        f["external_reactions/rotor_rl/magnitude"] = rot[1] * LBF_PER_N
        f["external_reactions/rotor_fl/magnitude"] = rot[2] * LBF_PER_N
        f["external_reactions/rotor_rr/magnitude"] = rot[3] * LBF_PER_N
        yaw_torque = YAW_K_M * (rot[2] + rot[3] - rot[0] - rot[1])
        f["external_reactions/rotor_torque/magnitude"] = yaw_torque * LBF_PER_N / FT
        wn, we, wd = self._wind
        kd = self._drag * MASS_KG
        f["external_reactions/drag_n/magnitude"] = -kd * (self.vn - wn) * LBF_PER_N
        f["external_reactions/drag_e/magnitude"] = -kd * (self.ve - we) * LBF_PER_N
        f["external_reactions/drag_d/magnitude"] = -kd * (self.vd - wd) * LBF_PER_N

    def step(
        self,
        dt_s: float,
        thrust_cmd_ned_m_s2: tuple[float, float, float],
        yaw_cmd_rad: float,
        motors_on: bool,
    ) -> None:
        # JSBSim advances in fixed frames; carry the remainder so its clock keeps up exactly
        self._debt_s += dt_s
        n = int(self._debt_s / self._frame_dt + 1e-9)
        self._debt_s -= n * self._frame_dt
        for _ in range(n):
            self._frame(thrust_cmd_ned_m_s2, yaw_cmd_rad, motors_on)
            if not self._fdm.run():
                raise DynamicsError("JSBSim run() failed")
            self._read_state()
