"""A simulated Rethink Baxter (robosuite 1.5, MuJoCo) that executes the grasp service's poses (issue #14).

It runs in its own venv (``make .venv-sim/.installed``: robosuite needs numpy < 2) and talks to the service over HTTP
only, through :mod:`clients.grasp_client`. ``scene`` builds the table, the object and the head camera; ``grasping``
executes one grasp and judges it from the simulator; ``objects`` is the seeded set of objects; ``selfcheck`` is
what the tests run in the sim's venv.
"""
