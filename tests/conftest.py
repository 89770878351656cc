import os

# Tests use one thread per library so that timings of other work on the 2 cores are not disturbed.
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")


# After the summary, the process leaves without the interpreter's teardown. One fresh-clone run of the whole
# suite (1,101 passed) then died with a segmentation fault in that teardown, in one of the native libraries
# the suite loads (torch, numba, onnxruntime, ray, torchrl); four other runs did not. The exit status
# is pytest's own. UAVBENCH_TEST_TEARDOWN=1 keeps the normal teardown, to look for the library at fault.
_EXIT_STATUS: list[int] = []


def pytest_sessionfinish(session, exitstatus):
    _EXIT_STATUS.append(int(exitstatus))


def pytest_unconfigure(config):
    if _EXIT_STATUS and os.environ.get("UAVBENCH_TEST_TEARDOWN") != "1":
        import sys

        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_EXIT_STATUS[-1])
