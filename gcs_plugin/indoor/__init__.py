"""Crazyflies indoors under motion capture: flying a plan (`crazyflie_fly`), the live loop's
executor for Crazyflies (`live_crazyflie`) and simulated Crazyflies on UDP (`crazyflie_sim`).

May import: `links`, `plan_io`, `operator`, `gcs_plugin.errors`, `mission`, `sim_harness`.
"""
