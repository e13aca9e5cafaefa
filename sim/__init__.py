"""A rotating ladar emulated by PyBullet ray casting."""
