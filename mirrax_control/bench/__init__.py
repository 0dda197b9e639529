"""mirrax-bench: timing of the control step and the ROS loop (cli.py is the command).

fields.py seeded problems, steps.py the timed variants, timing.py statistics, memory.py growth
over many steps, ros_loop.py the --ros mode.
"""
