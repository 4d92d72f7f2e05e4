"""PX4 parameter table of a simulated vehicle: names, types and PX4's defaults.

Defaults follow PX4 main (2025/26) for a multirotor; where the measured SITL flights in
`/work/shared/data/px4_sitl/*.json` list a value (e.g. NAV_ACC_RAD 2.0, MPC_XY_TRAJ_P 0.5) the
table uses it. Types are MAVLink parameter types: `MAV_PARAM_TYPE_INT32` (6) or
`MAV_PARAM_TYPE_REAL32` (9), as PX4 reports them.
"""

from __future__ import annotations

from dataclasses import dataclass

from sim_harness.errors import SimConfigError

PARAM_TYPE_INT32 = 6
PARAM_TYPE_REAL32 = 9


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: default value, MAVLink type, inclusive [min_value, max_value]."""

    default: float
    param_type: int = PARAM_TYPE_REAL32
    min_value: float = float("-inf")
    max_value: float = float("inf")


_F = PARAM_TYPE_REAL32
_I = PARAM_TYPE_INT32

PX4_PARAMS: dict[str, ParamSpec] = {
    # navigator / mission
    "MIS_TAKEOFF_ALT": ParamSpec(2.5, _F, 0.0, 1000.0),
    "NAV_ACC_RAD": ParamSpec(2.0, _F, 0.05, 200.0),
    "NAV_MC_ALT_RAD": ParamSpec(0.8, _F, 0.05, 5.0),
    "MIS_DIST_1WP": ParamSpec(900.0, _F, 0.0, 100000.0),
    "MIS_YAW_TMT": ParamSpec(-1.0, _F, -1.0, 20.0),
    # multicopter position control: speeds (m/s)
    "MPC_XY_CRUISE": ParamSpec(5.0, _F, 0.0, 20.0),
    "MPC_XY_VEL_MAX": ParamSpec(12.0, _F, 0.0, 20.0),
    "MPC_Z_V_AUTO_UP": ParamSpec(3.0, _F, 0.5, 8.0),
    "MPC_Z_V_AUTO_DN": ParamSpec(1.5, _F, 0.5, 4.0),
    "MPC_Z_VEL_MAX_UP": ParamSpec(3.0, _F, 0.5, 8.0),
    "MPC_Z_VEL_MAX_DN": ParamSpec(1.5, _F, 0.5, 4.0),
    "MPC_LAND_SPEED": ParamSpec(0.7, _F, 0.6, 4.0),
    "MPC_LAND_ALT1": ParamSpec(10.0, _F, 0.0, 122.0),
    "MPC_LAND_ALT2": ParamSpec(5.0, _F, 0.0, 122.0),
    "MPC_TKO_SPEED": ParamSpec(1.5, _F, 1.0, 5.0),
    "MPC_TKO_RAMP_T": ParamSpec(3.0, _F, 0.1, 10.0),
    # accelerations (m/s^2) and jerks (m/s^3)
    "MPC_ACC_HOR": ParamSpec(3.0, _F, 2.0, 15.0),
    "MPC_ACC_HOR_MAX": ParamSpec(5.0, _F, 2.0, 15.0),
    "MPC_ACC_UP_MAX": ParamSpec(4.0, _F, 2.0, 15.0),
    "MPC_ACC_DOWN_MAX": ParamSpec(3.0, _F, 2.0, 15.0),
    "MPC_JERK_AUTO": ParamSpec(4.0, _F, 1.0, 80.0),
    "MPC_JERK_MAX": ParamSpec(8.0, _F, 0.5, 500.0),
    "MPC_TILTMAX_AIR": ParamSpec(45.0, _F, 20.0, 89.0),
    # controller gains
    "MPC_XY_P": ParamSpec(0.95, _F, 0.0, 2.0),
    "MPC_Z_P": ParamSpec(1.0, _F, 0.0, 1.5),
    "MPC_XY_VEL_P_ACC": ParamSpec(1.8, _F, 1.2, 5.0),
    "MPC_XY_VEL_I_ACC": ParamSpec(0.4, _F, 0.0, 60.0),
    "MPC_XY_VEL_D_ACC": ParamSpec(0.2, _F, 0.1, 2.0),
    "MPC_Z_VEL_P_ACC": ParamSpec(4.0, _F, 2.0, 15.0),
    "MPC_Z_VEL_I_ACC": ParamSpec(2.0, _F, 0.2, 3.0),
    "MPC_Z_VEL_D_ACC": ParamSpec(0.0, _F, 0.0, 2.0),
    "MPC_XY_TRAJ_P": ParamSpec(0.5, _F, 0.1, 1.0),
    "MPC_XY_ERR_MAX": ParamSpec(2.0, _F, 0.1, 10.0),
    # return to launch
    "RTL_RETURN_ALT": ParamSpec(60.0, _F, 0.0, 150.0),
    "RTL_DESCEND_ALT": ParamSpec(30.0, _F, 0.0, 100.0),
    "RTL_LAND_DELAY": ParamSpec(0.0, _F, -1.0, 300.0),
    # commander: landing, failsafes
    "COM_DISARM_LAND": ParamSpec(2.0, _F, -1.0, 20.0),
    "COM_DISARM_PRFLT": ParamSpec(10.0, _F, -1.0, 20.0),
    "COM_SPOOLUP_TIME": ParamSpec(1.0, _F, 0.0, 5.0),
    "COM_DL_LOSS_T": ParamSpec(10.0, _I, 5.0, 300.0),
    "NAV_DLL_ACT": ParamSpec(0, _I, 0, 6),  # 0 off, 1 hold, 2 RTL, 3 land, 5 terminate, 6 disarm
    "COM_OF_LOSS_T": ParamSpec(1.0, _F, 0.0, 60.0),
    "COM_OBL_RC_ACT": ParamSpec(0, _I, 0, 7),  # 0 pos, 1 alt, 2 manual, 3 RTL, 4 land, 5 hold
    "COM_RCL_EXCEPT": ParamSpec(0, _I, 0, 31),
    "COM_LOW_BAT_ACT": ParamSpec(0, _I, 0, 3),  # 0 warn, 2 land, 3 RTL at crit + land at emerg.
    "COM_POS_FS_DELAY": ParamSpec(1.0, _F, 1.0, 100.0),
    "BAT_LOW_THR": ParamSpec(0.15, _F, 0.12, 0.5),
    "BAT_CRIT_THR": ParamSpec(0.07, _F, 0.05, 0.5),
    "BAT_EMERGEN_THR": ParamSpec(0.05, _F, 0.03, 0.5),
    "BAT1_N_CELLS": ParamSpec(4, _I, 1, 16),
    "BAT1_V_CHARGED": ParamSpec(4.05, _F, 3.0, 5.0),
    "BAT1_V_EMPTY": ParamSpec(3.6, _F, 2.5, 4.0),
    # geofence
    "GF_ACTION": ParamSpec(2, _I, 0, 5),  # 0 none, 1 warn, 2 hold, 3 RTL, 4 terminate, 5 land
    "GF_MAX_HOR_DIST": ParamSpec(0.0, _F, 0.0, 10000.0),
    "GF_MAX_VER_DIST": ParamSpec(0.0, _F, 0.0, 10000.0),
    # identification
    "MAV_SYS_ID": ParamSpec(1, _I, 1, 250),
    "MAV_TYPE": ParamSpec(2, _I, 0, 30),
    "SYS_AUTOSTART": ParamSpec(10040, _I, 0, 9999999),
}
# Actuator outputs (PX4 mixer module, INT32 as PX4 reports them): output function (0 disabled,
# 101.. motors, 301..306 "Peripheral via Actuator Set 1..6"), PWM min / max / disarmed value.
# Outputs 1..4 are the motors, as PX4's SIH quadrotor airframe (10040_sihsim_quadx) sets them.
for _n in range(1, 17):
    PX4_PARAMS[f"PWM_MAIN_FUNC{_n}"] = ParamSpec(100 + _n if _n <= 4 else 0, _I, 0, 2000)
    PX4_PARAMS[f"PWM_MAIN_MIN{_n}"] = ParamSpec(1000, _I, 800, 1400)
    PX4_PARAMS[f"PWM_MAIN_MAX{_n}"] = ParamSpec(2000, _I, 1600, 2200)
    PX4_PARAMS[f"PWM_MAIN_DIS{_n}"] = ParamSpec(900, _I, 0, 2200)
del _n


class ParamTable:
    """The live parameter values of one vehicle.

    `set` clamps nothing: values outside [min, max] are refused (returns False), so a GCS sees
    the old value echoed back. `version` counts accepted sets (consumers re-read on change).
    """

    def __init__(self, overrides: dict[str, float] | None = None) -> None:
        self._values: dict[str, float] = {k: float(s.default) for k, s in PX4_PARAMS.items()}
        self.version = 0
        for name, value in (overrides or {}).items():
            if name not in PX4_PARAMS:
                raise SimConfigError(f"unknown PX4 parameter {name!r} in overrides")
            if not self.set(name, value):
                spec = PX4_PARAMS[name]
                raise SimConfigError(
                    f"parameter {name}={value} outside [{spec.min_value}, {spec.max_value}]"
                )

    def get(self, name: str) -> float:
        """Current value (as float; INT32 parameters hold whole numbers)."""
        try:
            return self._values[name]
        except KeyError:
            raise SimConfigError(f"unknown PX4 parameter {name!r}") from None

    def set(self, name: str, value: float) -> bool:
        """Set a value; False if the name is unknown or the value out of range."""
        spec = PX4_PARAMS.get(name)
        if spec is None:
            return False
        v = float(value)
        if v != v or v < spec.min_value or v > spec.max_value:
            return False
        if spec.param_type == PARAM_TYPE_INT32:
            v = float(round(v))
        self._values[name] = v
        self.version += 1
        return True

    def names(self) -> list[str]:
        """All parameter names in a stable (sorted) order; index = MAVLink param_index."""
        return sorted(self._values)

    def type_of(self, name: str) -> int:
        """MAV_PARAM_TYPE of `name` (6 INT32, 9 REAL32)."""
        try:
            return PX4_PARAMS[name].param_type
        except KeyError:
            raise SimConfigError(f"unknown PX4 parameter {name!r}") from None

    def as_dict(self) -> dict[str, float]:
        """A copy of all current values."""
        return dict(self._values)
