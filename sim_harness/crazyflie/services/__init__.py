"""The CRTP services of the simulated Crazyflie, one module per port as in the firmware.

Each module's `handle(cf, pk)` answers one packet for its port on a `SimCrazyflie` (the vehicle
holds the state, see vehicle.py) and returns the reply packets; a malformed packet may raise
`struct.error`, `IndexError` or `ValueError`, which the vehicle records as "bad_packet".
Imports nothing from the vehicle at run time (its type only).
"""
