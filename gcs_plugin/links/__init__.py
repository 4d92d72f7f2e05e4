"""Vehicle links: one `VehicleLink` per vehicle (`base`), PX4 through MAVSDK (`px4`: connection,
commands, offboard; with its telemetry streams `px4_telemetry`, parameters `px4_params`, mission
transfers `px4_missions`, shared MAVSDK instances `px4_hosts` and `mavsdk_bridge`), Crazyflies
through cflib (`crazyflie`; its trajectory runner `crazyflie_trajectories`, cflib's drivers and
the broadcast start `crazyflie_broadcast`) and motion capture positions for them (`mocap`).

Owns the wire to a vehicle and nothing above it. May import: `gcs_plugin.errors`, `mission`
(data types only). Never imports another room of `gcs_plugin`.
"""
