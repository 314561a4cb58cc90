# Each scan in its own sensor frame, no perturbation: what frame_protocol: null does with the data files' defaults
# (same variant names, same caches), written out for switching a paper-regime experiment back on the command line.
frame_protocol: realistic
