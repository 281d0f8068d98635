"""Jobs that compose the library into runs: terrain mapping, (later) episodes and sweeps."""
