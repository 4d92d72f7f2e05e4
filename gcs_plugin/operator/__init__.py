"""The operator's side: the session (what was drawn, where the show stands: `session`), its journal
(`journal`), the live loop from camera frames to the swarm (`live`), live following of the pen
(`following`), keeping its tasks alive (`supervisor`) and the web console (`console/`).

May import: `swarm`, `preflight`, `links`, `gcs_plugin.errors`, `gcs_plugin.flight_defaults`,
`gesture`, `mission`. Never imports `indoor`, `demo` or `cli`.
"""
