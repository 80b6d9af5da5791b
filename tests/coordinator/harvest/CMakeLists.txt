# tests/coordinator/harvest (being written)
