"""The light output on PX4: checked and configured before arming.

PX4 drives a payload output from `MAV_CMD_DO_SET_ACTUATOR` only when that output's function is
"Peripheral via Actuator Set n" (`PWM_MAIN_FUNC<output>` = 300 + n); otherwise it accepts the
command and nothing changes (measured on PX4 SITL, shared/px4_sitl/README.md). `dronepaint fly`
therefore reads the parameter of the plan's light output before arming, sets it when it differs
and reads it back. The value is airframe configuration, kept after the flight (a light-painting
airframe needs it for every show); what was there before is recorded in fly_summary.json.
"""

from __future__ import annotations

from gcs_plugin.errors import LinkError
from gcs_plugin.links.base import VehicleLink
from mission.config import LightConfig


def light_param_name(light: LightConfig) -> str:
    """PX4's output-function parameter of the light output, e.g. PWM_MAIN_FUNC9."""
    return f"PWM_MAIN_FUNC{light.output}"


async def ensure_light_output(link: VehicleLink, light: LightConfig,
                              timeout_s: float = 10.0) -> dict:
    """Make the light output a "Peripheral via Actuator Set" output; {param, was, now}.

    Raises LinkError naming the vehicle when the parameter is missing (an autopilot without
    PX4's output functions: plan with --light-command servo there) or does not read back."""
    if light.command != "actuator":
        return {"param": None, "was": None, "now": None, "command": light.command}
    name, want = light_param_name(light), float(light.px4_output_function)
    get = getattr(link, "get_param", None)
    if get is None:
        raise LinkError(link.name, "light output", "this link has no parameter access")
    try:
        was = await get(name, timeout_s)
    except LinkError as exc:
        raise LinkError(link.name, "light output",
                        f"{name} not readable ({exc.detail}): no PX4 output function for the "
                        f"light; plan with --light-command servo for autopilots without it"
                        ) from exc
    if round(was) != round(want):
        await link.set_param(name, want, timeout_s)
        now = await get(name, timeout_s)
        if round(now) != round(want):
            raise LinkError(link.name, "light output",
                            f"{name} reads {now:g} after setting {want:g}")
    return {"param": name, "was": round(was), "now": round(want), "command": light.command}


def px4_light_kwargs(light: LightConfig) -> dict:
    """PX4Link keyword arguments that make it command `light` and confirm it from the vehicle's
    reported outputs (ACTUATOR_OUTPUT_STATUS of the light output)."""
    return {"light_output": light.output, "light_on_above_us": light.on_above_us,
            "light_set": light.actuator_set}
