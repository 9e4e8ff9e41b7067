"""The run's record: the MCAP log and everything that reads it.

The topic contract and its schemas (:mod:`.contract`), kept within the Foxglove viewer's rules
(:mod:`.viewer_rules`); the writer (:mod:`.writer`: a bounded queue drained by a thread; its
process variant in :mod:`.process`) and the live view (:mod:`.live`); the reader and the tools
(:mod:`.reader`, :mod:`.inspect`, :mod:`.recover`, :mod:`.plot`, :mod:`.export`, :mod:`.replay`).
"""
