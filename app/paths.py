"""Where the project's data files live (robot models, URDFs, shipped example files)."""

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
ASSETS = REPO_ROOT / "assets"
ROBOTS = ASSETS / "robots"
URDF = ASSETS / "urdf"
EXAMPLES = ASSETS / "examples"
