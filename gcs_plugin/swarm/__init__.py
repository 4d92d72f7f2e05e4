"""The swarm flown as one: connect, upload and synchronized start (`fleet`), the missions watched to
their end with the drop-out policy (`monitor`, on the vehicles' `tracks`), one flight of planned
missions from start to summary (`flight`, what `dronepaint fly` runs, in steps: `fly_options`,
`fly_run`, `fly_checks`, `fly_mission`, `fly_offboard`, `fly_wrap_up`, `fly_report`), how a
stroke is streamed on PX4 (`execution`), the swarm-wide live guard (`separation_guard`), what
happens to the vehicles still in the air on every exit path (`end_action`) and the flight's
records (`flight_record`, `fly_summary`).

May import: `links`, `preflight`, `plan_io`, `rtk`, `gcs_plugin.errors`, `flight_defaults`,
`mission`. Never imports `operator`, `indoor`, `demo` or `cli`.
"""
