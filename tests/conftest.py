import os

# Tests use one thread per library so that timings of other work on the 2 cores are not disturbed.
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
