# coordinator/harvest (being written)
