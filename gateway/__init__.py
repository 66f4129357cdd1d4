"""The bus gateway (DroneCAN / MAVLink host of the controller FMU). Not built yet."""
