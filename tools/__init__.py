"""Command-line analysis, benchmark and plotting scripts (run as ``python tools/NAME.py``)."""
