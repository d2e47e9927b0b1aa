# R1: the max height over the 1 ms samples, in m.
name: height
