"""Plan directories' files beyond `mission.files`: timed trajectories
(`vehicle_<id>.trajectory.csv`, `trajectory_files`) and show-scale plan directories written fast
(`show_files`).

May import: `gcs_plugin.errors`, `mission`.
"""
