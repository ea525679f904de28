"""Test suite: real MuJoCo physics, Pinocchio dynamics, HDF5 files and python-can buses."""
