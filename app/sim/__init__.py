"""The simulator layer: the only code that talks to PyBullet, always through a client id."""

from app.sim.client import BulletClient

__all__ = ["BulletClient"]
