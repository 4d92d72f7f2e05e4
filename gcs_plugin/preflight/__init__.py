"""Before anything is armed: the vehicle must stand where the plan expects it (`home_check`), have
the battery for the show (`battery`), drive its light output (`lights`) and have its own
parameters saved before they are tuned (`param_store`).

May import: `links`, `gcs_plugin.errors`, `mission`.
"""
