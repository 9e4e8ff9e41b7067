"""Experiments built from whole runs: the paper's Sec. IV (:mod:`.paper`)."""
