"""Arms and their dynamics: DH tables and presets, URDF generation and checks, the Pinocchio ``Robot``
(joint-space and workspace dynamics). Imports nothing of the package but ``errors`` and ``validate``."""
