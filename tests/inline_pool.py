"""An executor that runs each job at ``submit``, in this process: tests replace a spawned pool with it
(monkeypatched functions then apply inside the jobs)."""

from concurrent.futures import Future


class InlinePool:
    def __init__(self, *a, **k):
        pass

    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False

    def submit(self, fn, *args, **kwargs):
        f = Future()
        f.set_result(fn(*args, **kwargs))
        return f
