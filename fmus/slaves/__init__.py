"""FMI 2.0 co-simulation slaves (pythonfmu): variable lists and calls into the physics modules."""
