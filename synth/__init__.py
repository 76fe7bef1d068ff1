"""A synthetic data engine: labelled RGB-D grasp datasets rendered with MuJoCo, in Cornell's layout (issue #33).

It never imports ``app`` or ``clients`` (and ``app`` never imports it): what it shares with the service is the
dataset format, written to what ``app/datasets/cornell.py`` reads. The data flow, one module each:

``library`` (objects: parametric ``shapes``, ``meshes`` from pybullet's, robosuite's or the user's files) →
``scene`` (MuJoCo: table, lights, drop and settle) → ``camera`` (a random pose and preset) → ``render`` (one
renderer per process) → ``labels`` (``antipodal`` contact pairs, ``collision`` of the gripper, rectangles) →
``noise`` (a structured-light sensor) → ``writer`` (the folder); ``frame`` runs one frame, ``run`` many (here, in
processes or on Dask), ``cli`` is ``python -m synth``. Everything but ``scene``, ``render``, ``frame``'s attempt and
``run`` is plain numpy, importable without MuJoCo.
"""
