"""Workflows over the library (app, detectors): episodes, training frames, benchmarks, the paper's
reproductions, in-cell calibration and perception. docs/architecture.md maps the modules."""
