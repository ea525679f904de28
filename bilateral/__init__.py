"""The bilateral session: both arms at 500 Hz, operator, logger, link, safety and the CLIs."""
