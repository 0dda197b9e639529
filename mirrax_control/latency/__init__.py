"""Latency compensation: the commands sent and what they did to the robot since a measurement.

The controller's q is measured some time before the cycle that uses it (the measurement's age by
its stamp: transport, queueing and, on a busy machine, waiting for the CPU). Solving Eq. (18) at
that q gives a command for where the robot was, not where it is when the command takes effect.
commands.py logs every command with its time; predict.py moves the measured q forward to now
with the commands in effect since its stamp (wheels velocity-commanded, legs position-commanded).
"""
