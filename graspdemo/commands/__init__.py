"""Sub-commands of the `graspdemo` CLI, one module each (see graspdemo.cli)."""
