"""The operator's side: the session (what was drawn, where the show stands: `session`, with its
`commands`, `effects`, `strokes` and `drawing_json`), its journal (`journal`), the live loop from
camera frames to the swarm (`live`: `perception` → session → `executor`, configured by
`live_config`; the executor's parts `battery_checks`, `painting_flight`, `painting_timing`,
`painting_record`, `console_feed`, `follow_feed`), live following of the pen (`following`),
keeping its tasks alive (`supervisor`) and the web console (`console/`).

May import: `swarm`, `preflight`, `links`, `rtk`, `plan_io`, `gcs_plugin.errors`,
`gcs_plugin.flight_defaults`, `gesture`, `mission`. Never imports `indoor`, `demo` or `cli`.
"""
