"""Research apparatus: the Table I experiment tool, pre-registered result folders and the
policy diagnostics behind results/README.md. Not needed to use the stack."""
