"""The bus gateway: hosts the controller FMU on the vehicle's buses (docs/gateway.md).

DroneCAN / VESC ESCs on CAN (``gateway.dronecan``, ``gateway.vesc``), MAVLink sensors, goals, arming
and status in the uvms dialect (``gateway.mavlink``, with signing), the TOML configuration
(``gateway.config``), the pure safety logic (``gateway.safety``), the controller and planner FMU
hosts (``gateway.fmu_host``, ``gateway.goals``), the lifecycle and fixed-rate loop
(``gateway.loop``), recording and replay (``gateway.recording``, ``gateway.replay``), bus reopening
(``gateway.busio``), the operator's status line (``gateway.status``) and the commands
``uvms gateway`` / ``uvms replay`` (``gateway.cli``).
"""
