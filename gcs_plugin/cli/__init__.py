"""The `dronepaint` command line: one module per command (`*_cmd`), the options several commands
share (`flight_args`: fly and run; `indoor_args`), argument types (`arg_types`), `fly`'s plans
(`fly_plans`) and signals (`fly_interrupt`), `run`'s input (`run_input`), and the exit codes
(`main`). The only place that prints for the user and exits.

May import every room; nothing imports it.
"""
