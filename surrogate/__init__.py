"""surrogate: designs of experiments, kriging and calibration (arrays in, arrays out)."""
