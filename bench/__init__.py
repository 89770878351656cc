"""The benchmark harness: CLI, evaluation, rendering, speed benchmarks, the experiment runner and reports."""
