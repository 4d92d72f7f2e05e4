"""PX4's actuator outputs of a simulated vehicle: output functions, actuator sets and PWM values.

Re-implemented from PX4's mixer module (`src/lib/mixer_module`) as measured on PX4 SITL
(`../shared/px4_sitl/README.md`, "Known quirks"):

- Output n (1..16, the MAIN outputs) does what its parameter `PWM_MAIN_FUNCn` says: 0 disabled
  (PX4's default), 101..104 motors 1..4 (the SIH quadrotor airframe sets outputs 1..4 so),
  301..306 "Peripheral via Actuator Set 1..6".
- `MAV_CMD_DO_SET_ACTUATOR` (187), as a command or a mission item, sets the actuator-set values
  (param1..6 = sets 1..6, −1..+1, NaN = unchanged; param7 = index, only 0 addresses sets 1..6,
  as PX4's FunctionActuatorSet). Until a set is given a value it is NaN.
- A peripheral output reads `PWM_MAIN_DISn` (900 µs) while disarmed or while its set is NaN, else
  PX4's linear map −1..+1 → `PWM_MAIN_MINn`..`PWM_MAIN_MAXn` (1000..2000 µs): +1 → 2000,
  −1 → 1000, 0 → 1500. Motors read the disarmed value disarmed, `motor_armed_us` armed. A
  disabled output reads 0 (no pulse).
- Without a peripheral function on any output the command is accepted and nothing changes.

`DO_SET_SERVO` (183) is not PX4's way: PX4 answers it UNSUPPORTED. For "autopilots that accept
it" (`accept_servo=True`) it drives output n with the raw PWM given, regardless of the function.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

__all__ = [
    "FUNC_ACTUATOR_SET_1",
    "FUNC_ACTUATOR_SET_6",
    "N_OUTPUTS",
    "ActuatorOutputs",
]

N_OUTPUTS = 16
N_SETS = 6
FUNC_MOTOR_1 = 101
FUNC_MOTOR_MAX = 112
FUNC_ACTUATOR_SET_1 = 301
FUNC_ACTUATOR_SET_6 = 306
LIGHT_ON_ABOVE_US = 1500


class ActuatorOutputs:
    """The actuator-set values and the 16 MAIN outputs of one vehicle (module docstring).

    `params` is the vehicle's live parameter table (`.get(name)`, `.version`; PWM_MAIN_FUNCn/
    MINn/MAXn/DISn), so a ground station that sets `PWM_MAIN_FUNC9 = 301` changes output 9 at once.
    """

    def __init__(self, params: Any, motor_armed_us: int = 1500) -> None:
        self._params = params
        self._param: Callable[[str], float] = params.get
        self._funcs_version = -1
        self._light_outputs: list[int] = []
        self._sets: list[float] = [math.nan] * N_SETS
        self._servo_us: dict[int, int] = {}  # DO_SET_SERVO, only when accepted
        self.motor_armed_us = int(motor_armed_us)

    @property
    def actuator_sets(self) -> tuple[float, ...]:
        """Values of actuator sets 1..6 (NaN: never set)."""
        return tuple(self._sets)

    def set_actuator(self, values: Sequence[float], index: float = 0.0) -> bool:
        """DO_SET_ACTUATOR: `values` = param1..6; NaN keeps a set; True if a set changed.
        PX4 clamps nothing here; the output map limits to MIN..MAX. index != 0 is ignored."""
        if not math.isfinite(index) or round(index) != 0:
            return False
        changed = False
        for i, v in enumerate(list(values)[:N_SETS]):
            if v is not None and math.isfinite(v) and v != self._sets[i]:
                self._sets[i] = float(v)
                changed = True
        return changed

    def set_servo(self, output: int, pwm_us: int) -> None:
        """DO_SET_SERVO on an autopilot that accepts it: raw PWM on output 1..16."""
        self._servo_us[int(output)] = int(pwm_us)
        self._funcs_version = -1

    def function(self, n: int) -> int:
        """PWM_MAIN_FUNCn of output n (1..16)."""
        return int(self._param(f"PWM_MAIN_FUNC{n}"))

    def output_us(self, n: int, armed: bool) -> int:
        """The value output n (1..16) puts out now, µs (0: disabled)."""
        if n in self._servo_us:
            return self._servo_us[n]
        func = self.function(n)
        dis = int(self._param(f"PWM_MAIN_DIS{n}"))
        if FUNC_MOTOR_1 <= func <= FUNC_MOTOR_MAX:
            return self.motor_armed_us if armed else dis
        if FUNC_ACTUATOR_SET_1 <= func <= FUNC_ACTUATOR_SET_6:
            v = self._sets[func - FUNC_ACTUATOR_SET_1]
            if not armed or not math.isfinite(v):
                return dis
            lo, hi = self._param(f"PWM_MAIN_MIN{n}"), self._param(f"PWM_MAIN_MAX{n}")
            v = min(max(v, -1.0), 1.0)
            return round(lo + (v + 1.0) * 0.5 * (hi - lo))
        return 0

    def outputs_us(self, armed: bool) -> list[int]:
        """All 16 outputs, µs (SERVO_OUTPUT_RAW servo1..16, ACTUATOR_OUTPUT_STATUS)."""
        return [self.output_us(n, armed) for n in range(1, N_OUTPUTS + 1)]

    def light_outputs(self) -> list[int]:
        """The outputs that drive a light: peripheral functions 301..306, and outputs set by an
        accepted DO_SET_SERVO."""
        if self._funcs_version != self._params.version:
            self._funcs_version = self._params.version
            sets = range(FUNC_ACTUATOR_SET_1, FUNC_ACTUATOR_SET_6 + 1)
            self._light_outputs = [n for n in range(1, N_OUTPUTS + 1) if self.function(n) in sets]
        if not self._servo_us:
            return self._light_outputs
        return sorted(set(self._light_outputs) | set(self._servo_us))

    def light_us(self, armed: bool) -> dict[int, int]:
        """{output: µs} of the light outputs."""
        return {n: self.output_us(n, armed) for n in self.light_outputs()}

    def light_on(self, armed: bool) -> bool:
        """The light is on when a light output reads above 1500 µs (what the vehicle outputs)."""
        return any(v > LIGHT_ON_ABOVE_US for v in self.light_us(armed).values())
