# tests/hardware (being written)
