#!/usr/bin/env python3
"""LFSN-Direct and LFSN-ORVI as ncnn graphs (the same convolutions, pooling, align_corners
upsampling and tiled residual adds as src/net/graph.rs), timed on ncnn's Vulkan backend: a reference point for the
networks' speed, measured on the machine at hand. Random weights (the time does not depend on them).

    pip install ncnn numpy
    python3 tools/ncnn-reference.py [--size 256] [--model direct|orvi] [--runs 5]

Prints JSON: ms per synthesis (median of --runs after one warm-up run) in f32 and in ncnn's
default f16 storage/arithmetic where the device has it.
"""
import argparse
import json
import os
import statistics
import sys
import tempfile
import time

import numpy as np

ENCODER = [32, 64, 128, 256]
DECODER = [128, 128, 128, 256]
CORNERS = 16


class Graph:
    """ncnn .param lines and .bin bytes, with a Split wherever a blob has several readers."""

    def __init__(self, rng):
        self.rng = rng
        self.layers = []  # [type, name, inputs, outputs, params]
        self.weights = []
        self.readers = {}

    def layer(self, kind, name, inputs, outputs, params=""):
        for b in inputs:
            self.readers[b] = self.readers.get(b, 0) + 1
        self.layers.append([kind, name, list(inputs), list(outputs), params])

    def conv(self, name, x, cin, cout, out, relu=True):
        w = (self.rng.standard_normal(cout * cin * 9) * np.sqrt(2.0 / (cin * 9))).astype(np.float32)
        b = np.zeros(cout, np.float32)
        self.weights.append(np.zeros(1, np.uint32).tobytes() + w.tobytes() + b.tobytes())
        act = " 9=1" if relu else ""
        self.layer("Convolution", name, [x], [out], f"0={cout} 1=3 4=1 5=1 6={w.size}{act}")

    def text(self):
        # Route every multiply-read blob through a Split.
        lines = []
        splits = {b: n for b, n in self.readers.items() if n > 1}
        taken = {b: 0 for b in splits}
        for kind, name, ins, outs, params in self.layers:
            ins = list(ins)
            for i, b in enumerate(ins):
                if b in splits:
                    ins[i] = f"{b}_s{taken[b]}"
                    taken[b] += 1
            lines.append((kind, name, ins, outs, params))
            for b in outs:
                if b in splits:
                    n = splits[b]
                    lines.append(("Split", f"{b}_split", [b], [f"{b}_s{k}" for k in range(n)], ""))
        blobs = set()
        for _, _, ins, outs, _ in lines:
            blobs.update(ins)
            blobs.update(outs)
        out = ["7767517", f"{len(lines)} {len(blobs)}"]
        for kind, name, ins, outs, params in lines:
            out.append(f"{kind} {name} {len(ins)} {len(outs)} {' '.join(ins)} {' '.join(outs)} {params}".rstrip())
        return "\n".join(out) + "\n"


def tiled(g, name, skip, skip_c, cout):
    """The skip tensor's channels repeated to cout (channel c takes skip channel c mod skip_c)."""
    if skip_c == cout:
        return skip
    copies = cout // skip_c
    g.layer("Concat", f"{name}_tile", [skip] * copies, [f"{name}_tiled"], "0=0")
    return f"{name}_tiled"


def branch(g, prefix, x, cin, render=None):
    skips, skip_c = [], []
    for k in range(4):
        c = ENCODER[k]
        g.conv(f"{prefix}_enc{k+1}_conv1", x, cin, c, f"{prefix}_enc{k+1}_t")
        g.conv(f"{prefix}_enc{k+1}_conv2", f"{prefix}_enc{k+1}_t", c, c, f"{prefix}_enc{k+1}_e")
        g.layer("Pooling", f"{prefix}_enc{k+1}_pool", [f"{prefix}_enc{k+1}_e"], [f"{prefix}_enc{k+1}_p"], "0=1 1=2 2=2")
        skips.append(f"{prefix}_enc{k+1}_e")
        skip_c.append(c)
        x, cin = f"{prefix}_enc{k+1}_p", c
    used, used_c = (skips, skip_c) if render is None else render[0]
    for k in reversed(range(4)):
        c = DECODER[k]
        g.conv(f"{prefix}_dec{k+1}_conv1", x, cin, c, f"{prefix}_dec{k+1}_a")
        g.conv(f"{prefix}_dec{k+1}_conv2", f"{prefix}_dec{k+1}_a", c, c, f"{prefix}_dec{k+1}_b")
        g.layer("Interp", f"{prefix}_dec{k+1}_up", [f"{prefix}_dec{k+1}_b"], [f"{prefix}_dec{k+1}_u"], "0=2 1=2.0 2=2.0 6=1")
        g.conv(f"{prefix}_dec{k+1}_conv3", f"{prefix}_dec{k+1}_u", c, c, f"{prefix}_dec{k+1}_c")
        if k == 0 and render is not None:
            res = render[1]
        else:
            res = tiled(g, f"{prefix}_dec{k+1}", used[k], used_c[k], c)
        g.layer("BinaryOp", f"{prefix}_dec{k+1}_add", [f"{prefix}_dec{k+1}_c", res], [f"{prefix}_dec{k+1}_out"], "0=0")
        x, cin = f"{prefix}_dec{k+1}_out", c
    return (skips, skip_c), x


def build(model, rvi):
    g = Graph(np.random.default_rng(0))
    g.layer("Input", "corners", [], ["corners"], "")
    render_skips, out = branch(g, "render", "corners", CORNERS)
    inputs = ["corners"]
    if model == "orvi":
        g.layer("Input", "rvi", [], ["rvi"], "")
        inputs.append("rvi")
        _, out = branch(g, "volume", "rvi", rvi, (render_skips, out))
    return g, inputs, out


def time_net(param, binary, inputs, out, size, rvi, fp16, runs):
    import ncnn

    net = ncnn.Net()
    net.opt.use_vulkan_compute = True
    net.opt.use_fp16_packed = fp16
    net.opt.use_fp16_storage = fp16
    net.opt.use_fp16_arithmetic = fp16
    if net.load_param(param) != 0 or net.load_model(binary) != 0:
        sys.exit("ncnn could not load the generated graph")
    data = {
        "corners": np.full((CORNERS, size, size), 0.5, np.float32),
        "rvi": np.full((rvi, size, size), 0.25, np.float32),
    }
    times = []
    for i in range(runs + 1):
        ex = net.create_extractor()
        for name in inputs:
            ex.input(name, ncnn.Mat(data[name]))
        t = time.perf_counter()
        ret, y = ex.extract(out)
        if ret != 0:
            sys.exit(f"ncnn extract failed ({ret})")
        if (y.c, y.h, y.w) != (128, size, size):
            sys.exit(f"the graph's output is {y.c} x {y.h} x {y.w}, not 128 x {size} x {size}")
        if i > 0:  # the first run pays the pipeline compiles
            times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--model", choices=["direct", "orvi"], default="direct")
    ap.add_argument("--rvi", type=int, default=16)
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    if args.size % 16 or args.size <= 0:
        sys.exit("--size must be a positive multiple of 16")
    g, inputs, out = build(args.model, args.rvi)
    convs = sum(1 for layer in g.layers if layer[0] == "Convolution")
    expect = 20 if args.model == "direct" else 40
    if convs != expect:
        sys.exit(f"built {convs} convolutions, expected {expect}")
    with tempfile.TemporaryDirectory() as d:
        param, binary = os.path.join(d, "lfsn.param"), os.path.join(d, "lfsn.bin")
        with open(param, "w") as f:
            f.write(g.text())
        with open(binary, "wb") as f:
            f.write(b"".join(g.weights))
        result = {"model": args.model, "size": args.size, "runs": args.runs, "convolutions": convs}
        for label, fp16 in [("f32_ms", False), ("fp16_default_ms", True)]:
            result[label] = time_net(param, binary, inputs, out, args.size, args.rvi, fp16, args.runs)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
