"""The `graspdemo` command line: the top layer, above `pipelines` (workflows) and `app`/`detectors` (the library)."""
