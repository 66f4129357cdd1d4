"""The HIL bench on virtual CAN. Not built yet."""
