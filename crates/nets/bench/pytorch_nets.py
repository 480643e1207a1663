#!/usr/bin/env python3
"""Θ and Φ of docs/method.md §2 built in PyTorch, timed on the CPU beside `tcod bench nets`.

The networks are written from the layer lists of docs/method.md §2 (the same shapes, parameter counts and
operators as tcod's), with PyTorch's default initialisation: the weights do not change the time.
Inputs are the deterministic ramp `tcod bench nets` uses. Not part of the test suite.

    pip install torch            # CPU use; any recent PyTorch 2
    python3 crates/nets/bench/pytorch_nets.py --threads 2 --size 512x512 --repeats 3
    RAYON_NUM_THREADS=2 tcod bench nets --size 512x512 --repeats 3 --device flex

`--train` times one Adam step (forward, loss, backward, update) at `--batch` and `--size`
instead, like `tcod bench train` (the loss here is a plain L1 on the output: the losses of
docs/method.md §3 are a few elementwise passes, a small share of a step).
"""

import argparse
import resource
import statistics
import sys
import time
import warnings

# Without NumPy installed PyTorch warns on import; nothing here needs it.
warnings.filterwarnings("ignore", message="Failed to initialize NumPy")

try:
    import torch
    from torch import nn
    import torch.nn.functional as F
except ImportError:
    sys.exit("pytorch_nets.py needs PyTorch: pip install torch")


def rconv(cin, cout):
    """Reflection padding 1, then a 3×3 convolution without padding."""
    return nn.Sequential(nn.ReflectionPad2d(1), nn.Conv2d(cin, cout, 3))


def layer_norm(channels):
    return nn.GroupNorm(1, channels, eps=1e-5)


class ConvNormPair(nn.Module):
    """rconv(i→m), LN, ReLU, rconv(m→o), LN, act."""

    def __init__(self, cin, mid, cout, final_relu=True):
        super().__init__()
        self.body = nn.Sequential(
            rconv(cin, mid), layer_norm(mid), nn.ReLU(),
            rconv(mid, cout), layer_norm(cout),
        )
        self.final_relu = final_relu

    def forward(self, x):
        y = self.body(x)
        return F.relu(y) if self.final_relu else y


def pool(x):
    return F.max_pool2d(x, 3, stride=2, padding=1)


def up_false(x):
    return F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=False)


class UNet(nn.Module):
    """U(cin, c0, cout, n, act)."""

    def __init__(self, cin, c0, cout, depth, final_relu=True):
        super().__init__()
        self.pre = ConvNormPair(cin, c0, c0)
        if depth > 1:
            self.process = UNet(c0, 2 * c0, 2 * c0, depth - 1)
        else:
            self.process = ConvNormPair(c0, 2 * c0, 2 * c0)
        self.post = ConvNormPair(3 * c0, c0, cout, final_relu)

    def forward(self, x):
        f = self.pre(x)
        return self.post(torch.cat([f, up_false(self.process(pool(f)))], 1))


class ResBlock(nn.Module):
    """R(i→o, k): BN, LeakyReLU, conv3, BN, LeakyReLU, convk, plus a ReLU'd 1×1 skip."""

    def __init__(self, cin, cout, kernel):
        super().__init__()
        self.body = nn.Sequential(
            nn.BatchNorm2d(cin), nn.LeakyReLU(0.2), nn.Conv2d(cin, cout, 3, padding=1),
            nn.BatchNorm2d(cout), nn.LeakyReLU(0.2),
            nn.Conv2d(cout, cout, kernel, padding=(kernel - 1) // 2),
        )
        self.skip = nn.Sequential(nn.Conv2d(cin, cout, 1), nn.ReLU())

    def forward(self, x):
        return self.body(x) + self.skip(x)


def tower(first_in):
    return nn.Sequential(ResBlock(first_in, 8, 5), ResBlock(8, 16, 3), ResBlock(16, 24, 3))


class Temporal(nn.Module):
    """Θ: α = sigmoid(out) of docs/method.md §2."""

    def __init__(self):
        super().__init__()
        self.dfeats = tower(2)
        self.cfeats = tower(6)
        self.pre = ConvNormPair(52, 24, 24)
        self.unet = UNet(24, 48, 48, 3)
        self.post = nn.Sequential(rconv(72, 24), layer_norm(24), nn.ReLU(), rconv(24, 1))

    def forward(self, d, c, dp, cp):
        def run(net, x):
            y = net(F.interpolate(x, scale_factor=0.5, mode="bilinear", align_corners=False))
            return F.interpolate(y, scale_factor=2, mode="bilinear", align_corners=True)

        x = torch.cat([run(self.dfeats, torch.cat([dp, d], 1)),
                       run(self.cfeats, torch.cat([cp, c], 1)), d, c], 1)
        f = self.pre(x)
        g = self.unet(pool(f))
        return torch.sigmoid(self.post(torch.cat([f, up_false(g)], 1)))


class Spatial(nn.Module):
    """Φ: s ≥ 0 of docs/method.md §2."""

    def __init__(self):
        super().__init__()
        self.pre = nn.Sequential(rconv(4, 24), nn.ReLU(), rconv(24, 24), nn.ReLU())
        self.unet = UNet(24, 48, 48, 3, final_relu=False)
        self.head = nn.Sequential(rconv(72, 48), nn.ReLU(), rconv(48, 24), nn.ReLU(),
                                  rconv(24, 1), nn.ReLU())

    def forward(self, x):
        f = self.pre(x)
        g = self.unet(pool(f))
        return self.head(torch.cat([f, up_false(g)], 1))


def ramp(batch, channels, height, width):
    """`0.1 + ((i·7919) mod 1000)/1000` over the flat index, as `tcod bench nets` feeds."""
    i = torch.arange(batch * channels * height * width, dtype=torch.int64)
    return (0.1 + ((i * 7919) % 1000).float() / 1000.0).reshape(batch, channels, height, width)


def inputs(net, batch, height, width):
    if net == "temporal":
        return [ramp(batch, c, height, width) for c in (1, 3, 1, 3)]
    return [ramp(batch, 4, height, width)]


def build(net):
    model = Temporal() if net == "temporal" else Spatial()
    expected = {"temporal": 4_454_049, "spatial": 4_439_857}[net]
    count = sum(p.numel() for p in model.parameters())
    if count != expected:
        sys.exit(f"{net}: {count} parameters, docs/method.md §2 says {expected}")
    return model


def time_runs(repeats, run):
    """Median and fastest wall time, and median CPU time of all threads, in ms."""
    run()  # warm-up: oneDNN primitive creation, first-touch allocations
    times, cpu_times = [], []
    for _ in range(repeats):
        start, cpu_start = time.perf_counter(), time.process_time()
        run()
        times.append((time.perf_counter() - start) * 1e3)
        cpu_times.append((time.process_time() - cpu_start) * 1e3)
    return statistics.median(times), min(times), statistics.median(cpu_times)


def parse_size(text):
    """WIDTHxHEIGHT, width first, as every tcod command reads it."""
    width, height = text.lower().split("x")
    return int(height), int(width)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=parse_size, default=(512, 512), help="WIDTHxHEIGHT")
    parser.add_argument("--threads", type=int, default=2, help="torch.set_num_threads")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs after a warm-up")
    parser.add_argument("--net", choices=["temporal", "spatial"], help="only this network")
    parser.add_argument("--train", action="store_true", help="time Adam steps instead")
    parser.add_argument("--batch", type=int, help="batch (default 1, or 4 with --train)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    height, width = args.size
    batch = args.batch or (4 if args.train else 1)
    nets = [args.net] if args.net else ["temporal", "spatial"]
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, "
          f"{'Adam step' if args.train else 'forward'} at batch {batch}, {width}x{height}")
    print(f"{'net':<9} {'device':<8} {'size':>9} {'median ms':>10} {'min ms':>9} {'cpu ms':>9} "
          f"{'peak MiB':>9}")
    for net in nets:
        model = build(net)
        xs = inputs(net, batch, height, width)
        if args.train:
            model.train()
            optimiser = torch.optim.Adam(model.parameters(), lr=1e-4)
            target = torch.full((batch, 1, height, width), 0.5)

            def step():
                optimiser.zero_grad(set_to_none=True)
                loss = (model(*xs) - target).abs().mean()
                loss.backward()
                optimiser.step()
                loss.item()

            median, fastest, cpu = time_runs(args.repeats, step)
        else:
            model.eval()

            def forward():
                with torch.inference_mode():
                    model(*xs).sum().item()

            median, fastest, cpu = time_runs(args.repeats, forward)
        size = f"{width}x{height}"
        # The process's peak resident memory so far (Linux: KiB): with --net, that one
        # network's steps, as `tcod bench train` reports its own.
        peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"{net:<9} {'torch':<8} {size:>9} {median:>10.1f} {fastest:>9.1f} {cpu:>9.1f} "
              f"{peak_mib:>9.0f}")


if __name__ == "__main__":
    main()
