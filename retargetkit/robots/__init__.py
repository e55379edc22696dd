"""Robot bundles: loading them, their collision pairs and MuJoCo FK, and drafting new ones (``generator``)."""
