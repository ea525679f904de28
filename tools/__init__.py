"""Tools for users: the demo, environment setup, analysis, rendering, CAN utilities and the soak.
Benchmarks are in tools/bench/, the research apparatus in tools/research/ (see tools/README.md)."""
