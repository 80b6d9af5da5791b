# tests/coordinator/localization (being written)
