# coordinator/journal (being written)
