"""The bilateral session: both arms at 500 Hz, operator, logger, link, safety, storage and the
collect / replay CLIs. Never imports :mod:`learning` (README: layout)."""
