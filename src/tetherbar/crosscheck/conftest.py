"""pytest: the cross-checks' doctests need their optional engines (``mujoco``, ``rotorpy``)."""

import importlib.util

#: The modules whose doctests build a MuJoCo model.
_NEEDS_MUJOCO = ["plant.py", "open_loop.py", "closed_loop.py", "rigid_plant.py", "rigid_loop.py"]

#: The modules that import RotorPy.
_NEEDS_ROTORPY = ["rotorpy_plant.py", "rotorpy_vehicle.py"]

collect_ignore = [
    *([] if importlib.util.find_spec("mujoco") else _NEEDS_MUJOCO),
    *([] if importlib.util.find_spec("rotorpy") else _NEEDS_ROTORPY),
]
