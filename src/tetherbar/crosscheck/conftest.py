"""pytest: the MuJoCo cross-check's doctests need the optional ``mujoco`` wheel."""

import importlib.util

#: The modules whose doctests build a MuJoCo model.
_NEEDS_MUJOCO = ["plant.py", "open_loop.py", "closed_loop.py", "rigid_plant.py", "rigid_loop.py"]

collect_ignore = [] if importlib.util.find_spec("mujoco") else _NEEDS_MUJOCO
