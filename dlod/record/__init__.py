"""Recording of every stream to MCAP in a child process, and replay.

- :mod:`dlod.record.schema`: the channels (topics, JSON schemas, drop tiers) and the time base;
- :mod:`dlod.record.messages`: builders of their messages;
- :mod:`dlod.record.writer`: :class:`~dlod.record.writer.Recorder`, the control process's side;
- :mod:`dlod.record.sink`: the child process that writes the file;
- :mod:`dlod.record.reader`: reading a recording back, a truncated one too;
- :mod:`dlod.record.replay`: ``dlod replay``, detection re-run offline and compared.

Nothing is imported here, so that the child process starts with the standard library and
``mcap`` only.
"""
