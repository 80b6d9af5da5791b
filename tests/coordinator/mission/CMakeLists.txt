# tests/coordinator/mission (being written)
