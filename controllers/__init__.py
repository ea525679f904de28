"""Joint-space controllers of the CRANE-X7: pure code, measurements in, torques out.

Pseudo-differentiation, disturbance observer, reaction-force observer on Pinocchio dynamics, the
position/force hybrid law and the 4-channel bilateral law. No simulator import: the session in
:mod:`bilateral` wires these to :mod:`sim`.
"""
