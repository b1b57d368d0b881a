"""The compiled engine of the closed loop: what it implements (``declaration.py``), the paper's period fused into one
compiled call (``fused_period.py`` and its kernels ``period_kernels.py``, which run the controller's compiled step,
``rbfcontrol/control/torque_step.py``, on its buffer),
the plant's RK4 step in C++ (``plant_step.cpp``, bound by ``native_plant.py``, called from kernels through
``native_call.py``). The equations they run are kernels of their own
concepts (``rbfcontrol/control/kernels.py``, ``rbfcontrol/model/kernels.py``: docs/architecture.md's table).
"""
