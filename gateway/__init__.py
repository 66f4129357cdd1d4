"""The bus gateway.

Built so far: the DroneCAN and VESC CAN codecs (``gateway.dronecan``, ``gateway.vesc``), the uvms
MAVLink dialect (``gateway.mavlink``), the TOML configuration (``gateway.config``), the pure safety
logic (``gateway.safety``), the controller-FMU host (``gateway.fmu_host``) and the gateway with its
lifecycle and fixed-rate loop (``gateway.loop``), run by ``uvms gateway --config FILE``. Not yet:
recording and replay, MAVLink signing enforcement, the VESC output path, bus reopening (docs/gateway.md).
"""
