"""The HIL bench: the plant FMU behind emulated DroneCAN ESCs, an emulated autopilot, arm controller
and ground station, closed-loop through the real gateway, with fault injection (docs/hil.md).

`uvms hil run SCENARIO` runs a scenario end to end (hil/runner.py); `uvms hil bench --config FILE`
runs the vehicle simulator alone (hil/bench.py).
"""
