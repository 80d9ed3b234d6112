"""A simulated rig behind the driver template's device interface (read, write, close).

The physics is tests/hardware_standin.py's ``Rig`` (its own RK4 in 1 ms sub-steps, not
ndsmc_core.plant), advanced in wall-clock time: ``write(v)`` holds v from the moment it
is called, as a DAC would, and ``read()`` returns the state now, as an ADC would.
The rig is switched on at the first ``read()`` (the driver's first sample), in x(0).
"""

from __future__ import annotations

import time

from hardware_standin import Rig


class RigDevice:
    """The template's device: x(0) = [-1, 3], the paper's initial state."""

    def __init__(self):
        self.rig = Rig((-1.0, 3.0))
        self.v = 0.0
        self.t0 = None
        self.writes = 0

    def _advance(self):
        if self.t0 is None:
            return
        self.rig.advance_to(time.monotonic() - self.t0, self.v)

    def read(self):
        if self.t0 is None:
            self.t0 = time.monotonic()
        self._advance()
        return self.rig.x1, self.rig.x2

    def write(self, v):
        self._advance()
        self.v = float(v)
        self.writes += 1

    def close(self):
        pass
