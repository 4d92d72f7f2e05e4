"""Vehicle links: one `VehicleLink` per vehicle (`base`), PX4 through MAVSDK (`px4`: connection,
commands, offboard; with its telemetry streams `px4_telemetry`, parameters `px4_params`, mission
transfers `px4_missions`, shared MAVSDK instances `px4_hosts` and `mavsdk_bridge`; `px4_links`
makes every command's PX4 links), PX4 through pymavlink for swarms past MAVSDK's reach
(`mavlink_link`; its sockets `mavlink_network`, telemetry `mavlink_telemetry`, parameters and
missions `mavlink_transfers`), Crazyflies
through cflib (`crazyflie`; its trajectory runner `crazyflie_trajectories`, cflib's drivers and
the broadcast start `crazyflie_broadcast`) and motion capture positions for them (`mocap`).

Owns the wire to a vehicle and nothing above it. May import: `gcs_plugin.errors`, `mission`
(data types only). Never imports another room of `gcs_plugin`.
"""
