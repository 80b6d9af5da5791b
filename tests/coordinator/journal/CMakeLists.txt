# tests/coordinator/journal (being written)
