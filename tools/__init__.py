"""Test and benchmark tools of the generated C, kept out of the wheel.

- :mod:`tools.cmain`: the C mains of the timing harnesses (``tools/templates``);
- :mod:`tools.fuzz`: the memory-safety fuzz harness ``tools/templates/fuzz_main.c``,
  built under ASan and UBSan;
- :mod:`tools.mcu`: cross-compilation for a Cortex-M4F, text size, stack and software
  double calls.

The tests, the benchmarks and ``.ci/run`` import them from a checkout (pytest puts the
repository root on ``sys.path``: ``pythonpath`` in ``pyproject.toml``).
"""
