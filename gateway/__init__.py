"""The bus gateway.

Built so far: the DroneCAN and VESC CAN codecs (``gateway.dronecan``, ``gateway.vesc``) and the uvms
MAVLink dialect (``gateway.mavlink``). The FMU host, the fixed-rate loop and safety come later.
"""
