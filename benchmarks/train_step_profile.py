"""Where one training step of each paper network spends its time on this CPU (one thread, batch 64).

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/train_step_profile.py [NAME ...] [--steps N] [--ops]

Per network: CPU seconds (``time.process_time``, robust to other processes on a shared machine) of
the data gather, forward, backward and optimiser parts of one Adam step on random windows of the
network's input shape (medians over ``--steps`` steps), the convolution kernels PyTorch ran
(``torch.profiler`` op names: ``mkldnn_convolution`` is oneDNN, ``slow_conv3d*`` the reference
path), the achieved multiply-accumulate rate of forward + backward against a float32 matrix product
of the same im2col size on one core, and the step with denormals flushed (`torch.set_flush_denormal`).
``--plain`` times the textbook Conv3d layers instead of the network's own lowering.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import torch  # noqa: E402
from torch import nn  # noqa: E402

from contactbench.learned.models import ARCHITECTURES, build_network  # noqa: E402
from contactbench.representations.spectral import shapes  # noqa: E402

NETWORKS = ["stft2dcnn", "stft3dcnn", "stft3dcnn-4+7", "stt3dcnn", "rt3dcnn", "lstm"]
BATCH, CLASSES, POOL = 64, 5, 4096


def conv_macs(net, x: torch.Tensor) -> list[tuple[int, int, int]]:
    """Per Conv3d layer (rows, depth, filters) of its im2col product on the textbook path (forward MACs = product)."""
    sizes, h = [], x.unsqueeze(1)
    for conv in getattr(net, "convs", []):
        out = conv(h)
        rows = out.shape[0] * out[0, 0].numel()
        sizes.append((rows, conv.weight[0].numel(), conv.weight.shape[0]))
        h = torch.relu(out)
    return sizes


def matmul_rate(sizes: list[tuple[int, int, int]], repeats: int = 20) -> float:
    """GMAC/s of float32 products (rows x depth) @ (depth x filters) of the same sizes (forward + 2 backward)."""
    macs, seconds = 0, 0.0
    for rows, depth, filters in sizes:
        a, b = torch.randn(rows, depth), torch.randn(depth, filters)
        g = torch.randn(rows, filters)
        for _ in range(3):
            a @ b
        start = time.process_time()
        for _ in range(repeats):
            a @ b
            g @ b.T
            a.T @ g
        seconds += time.process_time() - start
        macs += 3 * repeats * rows * depth * filters
    return macs / seconds / 1e9 if seconds else float("nan")


def step_parts(net, X, y, steps: int, plain: bool) -> dict[str, float]:
    """Median CPU seconds of the parts of one training step."""
    loss_fn = nn.CrossEntropyLoss()
    optimiser = torch.optim.Adam(net.parameters(), lr=1e-3)
    forward = net.plain_forward if plain and hasattr(net, "plain_forward") else net
    generator = torch.Generator().manual_seed(0)
    parts: dict[str, list[float]] = {"data": [], "forward": [], "backward": [], "optimiser": []}
    for step in range(steps + 3):
        t0 = time.process_time()
        batch = torch.randint(0, len(X), (BATCH,), generator=generator)
        xb, yb = X[batch], y[batch]
        t1 = time.process_time()
        optimiser.zero_grad()
        loss = loss_fn(forward(xb), yb)
        t2 = time.process_time()
        loss.backward()
        t3 = time.process_time()
        optimiser.step()
        t4 = time.process_time()
        if step >= 3:  # warm-up excluded
            for key, value in zip(parts, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
                parts[key].append(value)
    return {key: statistics.median(values) for key, values in parts.items()}


def kernels(net, X, y, plain: bool) -> str:
    """Convolution / matmul op names the profiler saw in one step, with their self CPU share."""
    from torch.profiler import ProfilerActivity, profile

    loss_fn = nn.CrossEntropyLoss()
    forward = net.plain_forward if plain and hasattr(net, "plain_forward") else net
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(3):
            net.zero_grad()
            loss_fn(forward(X[:BATCH]), y[:BATCH]).backward()
    events = prof.key_averages()
    total = sum(e.self_cpu_time_total for e in events) or 1
    keep = [e for e in events if any(k in e.key for k in ("conv", "mm", "lstm", "unfold", "col"))]
    keep.sort(key=lambda e: -e.self_cpu_time_total)
    return ", ".join(f"{e.key} {100 * e.self_cpu_time_total / total:.0f}%" for e in keep[:5])


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("names", nargs="*", default=NETWORKS)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--plain", action="store_true", help="textbook Conv3d layers instead of the lowering")
    parser.add_argument("--ops", action="store_true", help="list the profiler's convolution ops")
    args = parser.parse_args()
    torch.set_num_threads(1)
    try:  # as `train_network` does (absent before it did)
        from contactbench.learned.training import keep_freed_memory
    except ImportError:
        kept = False
    else:
        kept = keep_freed_memory()
    print(f"freed memory kept mapped: {kept}")
    print(f"torch {torch.__version__}, capability {torch.backends.cpu.get_cpu_capability()}, "
          f"mkldnn available {torch.backends.mkldnn.is_available()}, one thread, batch {BATCH}, CPU seconds")
    print(f"{'network':15s} {'data':>7s} {'fwd':>7s} {'bwd':>7s} {'adam':>7s} {'step ms':>8s} {'FTZ ms':>7s} "
          f"{'GMAC':>6s} {'GMAC/s':>7s} {'mm GMAC/s':>9s}")
    for name in args.names:
        torch.manual_seed(0)
        net = build_network(name, CLASSES, 7)
        X = torch.randn(POOL, *shapes(7)[ARCHITECTURES[name].representation])
        y = torch.randint(0, CLASSES, (POOL,))
        parts = step_parts(net, X, y, args.steps, args.plain)
        torch.set_flush_denormal(True)
        flushed = step_parts(net, X, y, args.steps, args.plain)
        torch.set_flush_denormal(False)
        step = sum(parts.values())
        sizes = conv_macs(net, X[:BATCH]) if not ARCHITECTURES[name].is_lstm else []
        macs = 3 * sum(r * d * f for r, d, f in sizes)  # forward + input and weight gradients (textbook count)
        rate = macs / (parts["forward"] + parts["backward"]) / 1e9 if macs else float("nan")
        print(f"{name:15s} {1e3 * parts['data']:7.2f} {1e3 * parts['forward']:7.2f} {1e3 * parts['backward']:7.2f} "
              f"{1e3 * parts['optimiser']:7.2f} {1e3 * step:8.2f} {1e3 * sum(flushed.values()):7.2f} "
              f"{macs / 1e9:6.3f} {rate:7.2f} {matmul_rate(sizes) if sizes else float('nan'):9.2f}", flush=True)
        if args.ops:
            print("   ", kernels(net, X, y, args.plain), flush=True)


if __name__ == "__main__":
    main()
