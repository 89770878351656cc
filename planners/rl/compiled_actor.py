"""The exported actor of :class:`planners.rl.numpy_actor.NumpyActor` as one compiled call (numba).

A 3-UAV decision is ~0.2M multiply-adds; in numpy it is ~20 calls (gathers, matmuls, adds) whose fixed
costs, not the arithmetic, set the latency. Here the whole actor (convolutions, local patch, linear layers,
the recurrent policy's LSTM, invalid-move mask, destination head, frontier-step bias) runs in one compiled
function that reads the simulator's canvas by the same tap offsets as ``NumpyActor.from_canvas`` and skips
zero inputs (most cells of the 0/1 channels). Same logits to float32 rounding (``tests/test_compiled_actor.py``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

try:
    from numba import njit

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - numba is a dependency; the numpy path stays the reference
    HAVE_NUMBA = False

KINDS = {"none": 0, "relu": 1, "tanh": 2}


class _Pack:
    """Arrays packed into one flat int and one flat float32 array, with offsets (numba's typed lists cost
    microseconds each to pass in; two arrays do not)."""

    def __init__(self) -> None:
        self.ints: list[np.ndarray] = []
        self.floats: list[np.ndarray] = []
        self.ni = 0
        self.nf = 0

    def i(self, a: np.ndarray) -> int:
        off = self.ni
        a = np.asarray(a, np.intp).reshape(-1)
        self.ints.append(a)
        self.ni += a.size
        return off

    def f(self, a: np.ndarray) -> int:
        off = self.nf
        a = np.asarray(a, np.float32).reshape(-1)
        self.floats.append(a)
        self.nf += a.size
        return off

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        ints = np.concatenate(self.ints) if self.ints else np.zeros(1, np.intp)
        floats = np.concatenate(self.floats) if self.floats else np.zeros(1, np.float32)
        return np.ascontiguousarray(ints, np.intp), np.ascontiguousarray(floats, np.float32)


if HAVE_NUMBA:
    @njit(cache=True, nogil=True)
    def _conv(src, base, I, io, O, K, F, wo, C, bo, from_canvas, relu):  # pragma: no cover - compiled
        # one convolution over a batch as a gather (n * O, K) and one BLAS matmul with the weights (K, C)
        # [+ a bias (C) at bo >= 0]; from the canvas the taps are offsets from each base, else indices into
        # each sample's row of src, -1 a zero and -2 a one (the bias row)
        n = base.shape[0]
        cols = np.empty((n * O, K), np.float32)
        for s in range(n):
            for o in range(O):
                r = s * O + o
                for t in range(K):
                    j = I[io + o * K + t]
                    if from_canvas:
                        cols[r, t] = src[0, base[s] + j]
                    elif j == -1:
                        cols[r, t] = 0.0
                    elif j == -2:
                        cols[r, t] = 1.0
                    else:
                        cols[r, t] = src[s, j]
        out = np.dot(cols, F[wo:wo + K * C].reshape(K, C))
        if bo >= 0:
            out += F[bo:bo + C]
        if relu:
            np.maximum(out, 0.0, out)
        return out.reshape(n, O * C)

    @njit(cache=True, nogil=True)
    def actor_kernel(canvas, origin, I, F, convs, lins, patch, mask, dests, step, lstm, h, c,
                     out):  # pragma: no cover - compiled
        """Logits of every window origin into ``out`` (n, A). ``convs`` rows: (taps offset, O, K, weights
        offset, C); ``lins``: (weights, K, M, bias, kind); ``patch``: (taps, P, weights) or P = 0; ``mask``:
        (on, offsets, moves, logit); ``dests``: (taps, O, K, weights, C, bias); ``step``: (on, offsets, weights);
        ``lstm``: (on, W_ih^T, W_hh^T, bias, hidden) after the first linear layer, its state ``h``, ``c``
        (n, hidden) advanced in place."""
        n = origin.shape[0]
        A = out.shape[1]
        rows = canvas.reshape(1, canvas.shape[0])  # the convolutions index their source by (sample, column)
        x = _conv(rows, origin, I, convs[0, 0], convs[0, 1], convs[0, 2], F, convs[0, 3], convs[0, 4], -1,
                  True, True)
        for L in range(1, convs.shape[0]):
            x = _conv(x, origin, I, convs[L, 0], convs[L, 1], convs[L, 2], F, convs[L, 3], convs[L, 4], -1,
                      False, True)
        for L in range(lins.shape[0]):
            wo, K, M, bo, kind = lins[L, 0], lins[L, 1], lins[L, 2], lins[L, 3], lins[L, 4]
            y = np.dot(x, F[wo:wo + K * M].reshape(K, M))
            if L == 0 and patch[1] > 0:
                P = patch[1]
                pc = np.empty((n, P), np.float32)
                for s in range(n):
                    for k in range(P):
                        pc[s, k] = canvas[origin[s] + I[patch[0] + k]]
                y += np.dot(pc, F[patch[2]:patch[2] + P * M].reshape(P, M))
            y += F[bo:bo + M]
            if kind == 1:
                np.maximum(y, 0.0, y)
            elif kind == 2:
                y = np.tanh(y)
            if L == 0 and lstm[0]:
                Hd = lstm[4]
                g = np.dot(y, F[lstm[1]:lstm[1] + M * 4 * Hd].reshape(M, 4 * Hd))
                g += np.dot(h, F[lstm[2]:lstm[2] + Hd * 4 * Hd].reshape(Hd, 4 * Hd))
                g += F[lstm[3]:lstm[3] + 4 * Hd]
                for s in range(n):  # torch's gate order: input, forget, cell, output
                    for k in range(Hd):
                        ig = 1.0 / (1.0 + np.exp(-g[s, k]))
                        fg = 1.0 / (1.0 + np.exp(-g[s, Hd + k]))
                        og = 1.0 / (1.0 + np.exp(-g[s, 3 * Hd + k]))
                        c[s, k] = fg * c[s, k] + ig * np.tanh(g[s, 2 * Hd + k])
                        h[s, k] = og * np.tanh(c[s, k])
                y = h.copy()
            x = y
        out[:, :] = x
        if mask[0]:
            for s in range(n):
                for a in range(A):
                    if I[mask[2] + a] and canvas[origin[s] + I[mask[1] + a]] == 2.0:
                        out[s, a] += F[mask[3]]
        nd = dests.shape[0]
        if nd > 0:
            z = _conv(rows, origin, I, dests[0, 0], dests[0, 1], dests[0, 2], F, dests[0, 3], dests[0, 4],
                      dests[0, 5], True, nd > 1)
            for L in range(1, nd):
                z = _conv(z, origin, I, dests[L, 0], dests[L, 1], dests[L, 2], F, dests[L, 3], dests[L, 4],
                          dests[L, 5], False, L < nd - 1)
            out += z
        if step[0]:
            for s in range(n):
                d0 = canvas[origin[s] + I[step[1]]]
                for a in range(A):
                    d = canvas[origin[s] + I[step[1] + 1 + a]] - d0
                    out[s, a] += F[step[2]] if d < 0.0 else (F[step[2] + 2] if d > 0.0 else F[step[2] + 1])


class CompiledActor:
    """The arrays of one NumpyActor for one canvas shape, and the compiled call over them."""

    def __init__(self, taps1: np.ndarray, w1: np.ndarray, convs: list[tuple[np.ndarray, np.ndarray]],
                 layers: list[tuple[np.ndarray, np.ndarray, str]], ptaps: np.ndarray | None,
                 wpatch: np.ndarray | None, nb: np.ndarray | None, moves: np.ndarray, mask_logit: float,
                 dest: tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] | None,
                 step_at: np.ndarray | None, step_w: np.ndarray | None, n_actions: int,
                 lstm: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None):
        pk = _Pack()
        convs_m = [(pk.i(taps1), *taps1.shape, pk.f(w1), w1.shape[1])]
        convs_m += [(pk.i(i), *i.shape, pk.f(w), w.shape[1]) for i, w in convs]
        lins_m = [(pk.f(w), *w.shape, pk.f(b), KINDS[k]) for w, b, k in layers]
        patch_m = (pk.i(ptaps), ptaps.size, pk.f(wpatch)) if ptaps is not None and wpatch is not None else (0, 0, 0)
        mask_m = (1, pk.i(nb), pk.i(moves.astype(np.intp)), pk.f(np.array([mask_logit]))) if nb is not None \
            else (0, 0, 0, 0)
        dest_m = [(pk.i(i), *i.shape, pk.f(w), w.shape[1], pk.f(b)) for i, w, b in (dest[1] if dest else [])]
        if dest is not None:  # the first layer reads the canvas by offsets
            dest_m[0] = (pk.i(dest[0]), *dest[0].shape, *dest_m[0][3:])
        step_m = (1, pk.i(step_at), pk.f(step_w)) if step_at is not None and step_w is not None else (0, 0, 0)
        lstm_m = (1, pk.f(lstm[0]), pk.f(lstm[1]), pk.f(lstm[2]), lstm[1].shape[0]) if lstm is not None \
            else (0, 0, 0, 0, 0)
        I, F = pk.arrays()

        def table(rows: list[Any], width: int) -> np.ndarray:
            return np.array(rows, np.int64).reshape(-1, width)

        self.args = (I, F, table(convs_m, 5), table(lins_m, 5), np.array(patch_m, np.int64),
                     np.array(mask_m, np.int64), table(dest_m, 6), np.array(step_m, np.int64),
                     np.array(lstm_m, np.int64))
        self.n_actions = n_actions
        self._no_state = (np.zeros((1, 1), np.float32), np.zeros((1, 1), np.float32))

    def __call__(self, canvas: np.ndarray, origin: np.ndarray,
                 state: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        out = np.empty((origin.size, self.n_actions), np.float32)
        h, c = self._no_state if state is None else state
        actor_kernel(canvas.reshape(-1), np.ascontiguousarray(origin.reshape(-1), np.intp), *self.args, h, c, out)
        return out
