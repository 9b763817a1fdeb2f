"""How concentrated is layered synthesis' error? The oracle (worst pixels ray cast first) and
edge-flag replacement, from two `--dump` files. usage: layered-oracle.py truth.st synth.st"""
import json, struct, sys
import numpy as np

def load(p):
    b = open(p, 'rb').read()
    n = struct.unpack('<Q', b[:8])[0]
    h = json.loads(b[8:8 + n])
    t = h['views']
    a, e = t['data_offsets']
    return np.frombuffer(b[8 + n + a:8 + n + e], dtype=np.float32).reshape(t['shape'])

truth, syn = load(sys.argv[1]), load(sys.argv[2])
corners = {0, 5, 30, 35}
inner = [v for v in range(36) if v not in corners]
T = truth[inner, ..., :3].astype(np.float64) * 255
S = syn[inner, ..., :3].astype(np.float64) * 255
err2 = ((T - S) ** 2).sum(-1)  # per pixel, summed over RGB
def psnr(m):
    return 10 * np.log10(255 ** 2 / max(m, 1e-12))
per_view = err2.reshape(len(inner), -1).mean(1) / 3
print('mean PSNR %.2f worst %.2f' % (np.mean([psnr(m) for m in per_view]), min(psnr(m) for m in per_view)))
# oracle: share of pixels (worst first, per view) to reach a mean of 45 dB per view
flat = err2.reshape(len(inner), -1)
for goal in (42, 45):
    need = 255 ** 2 / 10 ** (goal / 10) * 3 * flat.shape[1]
    shares = []
    for v in flat:
        s = np.sort(v)[::-1]
        rest = v.sum() - np.cumsum(s)
        k = int(np.argmax(rest <= need)) + 1 if v.sum() > need else 0
        shares.append(k / len(v))
    print('oracle %d dB: replace %.2f%% of pixels (max view %.2f%%)' % (goal, 100 * np.mean(shares), 100 * max(shares)))
# edge flags on the synthesised view: largest central difference, any of R, G, B
A = syn[inner].astype(np.float64) * 255
def grad(X):
    # central differences, as the bound's edge probes
    P = np.pad(X, ((0, 0), (1, 1), (1, 1), (0, 0)), mode='edge')
    gx = np.abs(P[:, 1:-1, 2:, :3] - P[:, 1:-1, :-2, :3]).max(-1)
    gy = np.abs(P[:, 2:, 1:-1, :3] - P[:, :-2, 1:-1, :3]).max(-1)
    return np.maximum(gx, gy)
g = grad(A)
def dilate(f):
    P = np.pad(f, ((0, 0), (1, 1), (1, 1)))
    o = f.copy()
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            o |= P[:, dy:dy + f.shape[1], dx:dx + f.shape[2]]
    return o
for thr, d in [(t, d) for t in (4, 8, 16, 32, 64) for d in (0, 1)]:
    f = g >= thr
    if d: f = dilate(f)
    e = np.where(f, 0, err2).reshape(len(inner), -1).mean(1) / 3
    ps = [psnr(m) for m in e]
    print('edge >= %3d dilate %d: %.2f%% pixels, mean %.2f worst %.2f' % (thr, d, 100 * f.mean(), np.mean(ps), min(ps)))
