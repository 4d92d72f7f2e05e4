"""The LED ring deck of the simulated Crazyflie: the colour it shows, read from its parameters.

As the firmware's ring deck: `ring.effect` 7 is the solid-colour effect, showing
`ring.solidRed/Green/Blue`; any other effect (0: off) or an all-zero colour shows nothing here.
"""

from __future__ import annotations

from collections.abc import Mapping

SOLID_EFFECT = 7  # ring.effect value of the solid-colour effect


def ring_color(params: Mapping[str, float]) -> tuple[int, int, int] | None:
    """The colour the LED ring shows for these parameter values, None when dark."""
    if int(params["ring.effect"]) != SOLID_EFFECT:
        return None
    rgb = tuple(int(params[f"ring.solid{c}"]) for c in ("Red", "Green", "Blue"))
    return rgb if any(rgb) else None  # type: ignore[return-value]
