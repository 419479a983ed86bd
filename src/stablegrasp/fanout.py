"""Fan-out of independent jobs over Ray workers, for ``evaluate --workers`` and ``benchmark``.

    stablegrasp evaluate ... --workers N [--ray-address HOST:PORT]
    stablegrasp benchmark ... [--workers N] [--ray-address HOST:PORT]

:func:`fan_out` keeps at most ``slots`` jobs in flight, one per slot (an actor that keeps its
environment between jobs, or nothing for plain tasks), and yields each result with the index of its
job as it finishes; callers put results back in job order, so a parallel run returns what a serial
one does. A job whose worker died (a crash, the OOM killer, a lost node) is redone once on a fresh
slot, with a line on stderr; a second death of the same job stops the run. When this machine's Ray
itself dies under the command (its raylet: ``ray stop`` run elsewhere, the OOM killer), nothing can
be redone: one line says so, and that the same command resumes. Ray itself starts and stops through
:mod:`stablegrasp.cluster` (``ray_session``).
"""

from __future__ import annotations

import sys
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

from stablegrasp.errors import UserError

Job = TypeVar("Job")


def fan_out(
    jobs: Sequence[Job],
    submit: Callable[[Job, Any], Any],
    *,
    slots: int,
    new_slot: Callable[[], Any] = lambda: None,
    label: Callable[[Job], str] = str,
) -> Iterator[tuple[int, Any]]:
    """Run every job, at most ``slots`` at a time; yield (job index, result) in the order they finish.

    ``submit(job, slot)`` starts a job on a free slot and returns its Ray object ref; ``new_slot()``
    makes a slot (an actor handle; None for tasks). A UserError raised in a worker is raised here as
    it is, one line, not inside Ray's traceback.
    """
    import ray
    from ray.exceptions import LocalRayletDiedError, NodeDiedError, RayActorError, RayTaskError, WorkerCrashedError

    waiting = deque((index, job, False) for index, job in enumerate(jobs))  # (index, job, redone)
    free = [new_slot() for _ in range(min(slots, len(waiting)))]
    running: dict[Any, tuple[int, Job, bool, Any]] = {}
    while waiting or running:
        while waiting and free:
            index, job, redone = waiting.popleft()
            slot = free.pop()
            running[submit(job, slot)] = (index, job, redone, slot)
        [ref], _ = ray.wait(list(running), num_returns=1)
        index, job, redone, slot = running.pop(ref)
        try:
            result = ray.get(ref)
        except LocalRayletDiedError:
            raise UserError(f"{label(job)}: this machine's Ray stopped under the command (its raylet died); "
                            "what finished is kept: run the same command again to resume") from None
        except (RayActorError, WorkerCrashedError, NodeDiedError) as exc:
            if redone:
                raise RuntimeError(f"{label(job)}: its Ray worker died twice ({type(exc).__name__}); stopping") from exc
            print(f"{label(job)}: its Ray worker died ({type(exc).__name__}); redoing it on a fresh worker",
                  file=sys.stderr, flush=True)
            waiting.appendleft((index, job, True))
            free.append(new_slot())  # the dead slot's actor is gone with its process
            continue
        except RayTaskError as exc:
            if isinstance(exc.cause, UserError):
                raise exc.cause from None
            raise
        free.append(slot)
        yield index, result
