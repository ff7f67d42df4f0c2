"""A process's wall clock shifted by TEST_CLOCK_SKEW_S seconds, as on a host whose clock is off.

tests/workers/test_clocks.py puts this folder on a worker's PYTHONPATH, so Python imports it at
start-up; time-machine then moves time.time(), datetime.now() and the like (not the monotonic
clock, which no host shares anyway) for that process and the pool processes it forks. A YADE child
is started without PYTHONPATH (simulations/runner.py, child_env) and keeps the host's clock.
"""

import os

if os.environ.get("TEST_CLOCK_SKEW_S"):
    from datetime import datetime, timedelta, timezone

    import time_machine

    skewed = datetime.now(timezone.utc) + timedelta(seconds=float(os.environ["TEST_CLOCK_SKEW_S"]))
    time_machine.travel(skewed, tick=True).start()
