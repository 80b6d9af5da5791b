# coordinator/mission (being written)
