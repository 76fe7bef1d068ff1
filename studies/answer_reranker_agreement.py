"""Whether the service's own answer re-ranking (``GRASP_ANSWER_RERANKER``, one request) answers what a robot gets
asking the defaults up to five times with ``exclude`` and re-ranking them itself (issue #32)::

    MUJOCO_GL=egl PYTHONPATH=. .venv-sim/bin/python studies/answer_reranker_agreement.py RERANKER.json SEED …

For each seed's cluttered table (three objects), as reset: the defaults' service answers are re-ranked as
``studies/paired_states.py --b-rerank`` does, and a service with ``GRASP_ANSWER_RERANKER`` is asked once. Prints per
table the rank each chose and whether the two executed rectangles are the same (to 0.5 px and 0.5°), then the
count. No grasp is executed.
"""

from __future__ import annotations

import contextlib
import json
import sys
from pathlib import Path

import numpy as np
from paired_states import OBJECTS, _reranked

from clients.baxter_sim.scene import BaxterScene
from clients.grasp_client import GraspClient
from clients.robot_client import PollPolicy, poll, spawned_service


def main(argv: list[str]) -> None:
    path, seeds = Path(argv[0]), [int(s) for s in argv[1:]]
    reranker = json.loads(path.read_text())
    policy = PollPolicy()
    same = 0
    with contextlib.ExitStack() as stack:
        plain = GraspClient(stack.enter_context(spawned_service()), timeout=60.0)
        served = GraspClient(
            stack.enter_context(spawned_service(settings={"GRASP_ANSWER_RERANKER": str(path.resolve())})), timeout=60.0
        )
        scene = stack.enter_context(BaxterScene(seeds[0], objects_per_scene=OBJECTS))
        for seed in seeds:
            scene.reset(seed)
            capture = scene.capture()
            first, _, _, _ = poll(scene, plain, capture, policy, sleep=lambda _: None, max_objects=OBJECTS)
            state: dict[str, int] = {}
            emulated = _reranked(scene, plain, capture, policy, first, reranker, int(reranker["answers"]), state)
            answer, _, _, _ = poll(scene, served, capture, policy, sleep=lambda _: None, max_objects=OBJECTS)
            if emulated is None or answer is None:
                print(f"table {seed}: emulated {emulated is not None}, served {answer is not None}")
                same += emulated is None and answer is None
                continue
            a, b = np.array(emulated.best.executed.rectangle), np.array(answer.best.executed.rectangle)
            agree = bool(np.abs(a[[0, 1, 3, 4]] - b[[0, 1, 3, 4]]).max() < 0.5 and abs(a[2] - b[2]) < np.radians(0.5))
            same += agree
            print(f"table {seed}: the robot's re-ranking chose answer {state.get('b_rank')}; the service's answer "
                  f"{'is the same' if agree else 'differs'} (answer_probability "
                  f"{(answer.raw['grasps'][0] or {}).get('answer_probability')})", flush=True)  # fmt: skip
    print(f"{same}/{len(seeds)} tables: the same answer")


if __name__ == "__main__":
    main(sys.argv[1:])
