# coordinator/localization (being written)
