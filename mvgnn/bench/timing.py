"""What the benchmark measures besides the chain: the time of a call (on a GPU after its queued
kernels have finished), its FLOPs, the machine (CPU model, the device, the ``torch.mm`` rate)
and the process's peak memory."""

from __future__ import annotations

import platform
import time


def machine() -> str:
    """The CPU model (from /proc/cpuinfo where there is one) and the platform."""
    name = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            name = next(line.split(":", 1)[1].strip() for line in f if "model name" in line)
    except (OSError, StopIteration):
        pass
    import os

    return f"{name}, {os.cpu_count()} logical cores, {platform.system()} {platform.release()}"


def matmul_gflops(size: int, repeats: int = 5, device="cpu") -> float:
    """The machine's fp32 matmul rate: median GFLOP/s of ``torch.mm`` on two fresh
    ``size x size`` matrices on ``device`` (reused buffers, so page faults do not count)."""
    import statistics

    import torch

    a, b = torch.randn(size, size, device=device), torch.randn(size, size, device=device)
    out = torch.empty(size, size, device=device)
    torch.mm(a, b, out=out)
    rates = []
    for _ in range(repeats):
        ms = _timed(lambda: torch.mm(a, b, out=out), device)
        rates.append(2 * size**3 / (ms / 1e3) / 1e9)
    return statistics.median(rates)


def peak_rss_mb() -> float:
    """The process's peak resident set size so far (MB)."""
    import resource
    import sys

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 1024**2 if sys.platform == "darwin" else peak / 1024


def _timed(fn, device=None) -> float:
    """Milliseconds of ``fn()``; on a GPU after its queued kernels have finished."""
    import torch

    sync = device is not None and torch.device(device).type == "cuda"
    if sync:
        torch.cuda.synchronize(device)
    start = time.perf_counter()
    fn()
    if sync:
        torch.cuda.synchronize(device)
    return 1e3 * (time.perf_counter() - start)


def device_name(device) -> str:
    """``cpu``, or the GPU's name (``cuda:0, NVIDIA H100 80GB HBM3``)."""
    import torch

    device = torch.device(device)
    if device.type != "cuda":
        return device.type
    return f"{device}, {torch.cuda.get_device_name(device)}"


def _flops(fn) -> int:
    """The FLOPs of ``fn()``, counted eagerly: code compiled by ``torch.compile``
    (``compile=true``) run under the counter stayed as slow as eager code afterwards."""
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    with torch.compiler.set_stance("force_eager"), FlopCounterMode(display=False) as counter:
        fn()
    return int(counter.get_total_flops())
