"""Log tools for sea-hil MCAP logs: ``sea-hil inspect | recover | plot | export | replay``.

Reading helpers for tests and reports live in :mod:`sea_hil.logtools.reader`
(:func:`read_topic`, :func:`read_arrays`, :class:`Log`); figures in
:func:`sea_hil.logtools.plot.plot_log`.
"""

from sea_hil.logtools.reader import Log, LogError, read_arrays, read_topic, scan

__all__ = ["Log", "LogError", "read_arrays", "read_topic", "scan"]
