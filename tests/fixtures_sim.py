"""Session fixtures for rendered virtual-rig scenes (owned by the sim module)."""
