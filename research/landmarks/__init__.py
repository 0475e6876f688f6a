"""The landmark analysis: whether the instruction's named landmark is in sight, the point the
words name (scenes), and those as per-decision inputs of recorded episodes (targets)."""
