"""Studies on top of the FMUs and the master: the monolithic reference, accuracy, harmonic
balance and Floquet analysis, and their reports."""
