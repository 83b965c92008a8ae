"""Which experts a batch updates, and with which samples: a bounded cost per batch.

A batch's samples fall into k of OGPoE's clusters and each of those experts is updated once, so
a batch costs k expert updates. With ``OGPoE(fitting=FitOptions(max_batch_updates=K))`` at most
K are: the experts with the most samples (their waiting samples included) are updated, and the
samples of the others wait for their expert's next update, in arrival order. Each expert keeps
at most `PENDING_PER_INDUCING` x M waiting samples (the newest; older ones are dropped and
counted), so the cost of a batch is bounded whatever the stream: at most K updates of at most
batch + 4 M samples. Without a bound every touched expert is updated with its samples at once
(the published method)."""

from __future__ import annotations

import copy

import numpy as np

__all__ = ["PENDING_PER_INDUCING", "PendingSamples"]

#: waiting samples an expert keeps, per inducing input (OGPoE's capacity: 4 M)
PENDING_PER_INDUCING = 4


class PendingSamples:
    """Per-expert samples (scaled inputs and outputs) waiting for their expert's next update."""

    def __init__(self, num_inducing: int):
        self.capacity = PENDING_PER_INDUCING * int(num_inducing)
        self.items: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    @property
    def n_samples(self) -> int:
        return sum(len(X) for X, _ in self.items.values())

    def copy(self) -> PendingSamples:
        other = copy.copy(self)
        other.items = dict(self.items)  # the arrays are never written in place
        return other

    def plan(self, labels, Xs, Rs, max_updates: int | None):
        """The updates of one batch: a list of (expert, X, R) in expert order, and the number of
        waiting samples dropped for the capacity. ``labels`` (n,) are the batch's clusters."""
        groups = {}
        for c in np.unique(labels):
            mask = labels == c
            groups[int(c)] = (Xs[mask], Rs[mask])
        for c, (Xw, Rw) in self.items.items():  # waiting samples first: they came first
            if c in groups:
                groups[c] = (np.concatenate([Xw, groups[c][0]]), np.concatenate([Rw, groups[c][1]]))
            else:
                groups[c] = (Xw, Rw)
        order = sorted(groups, key=lambda c: (-len(groups[c][0]), c))
        chosen = set(order if max_updates is None else order[:max_updates])
        self.items, dropped = {}, 0
        for c in order:
            if c in chosen:
                continue
            X, R = groups[c]
            if len(X) > self.capacity:
                dropped += len(X) - self.capacity
                X, R = X[-self.capacity :], R[-self.capacity :]
            self.items[c] = (X, R)
        return [(c, *groups[c]) for c in sorted(chosen)], dropped

    def arrays(self, n_features: int, n_outputs: int):
        """(experts (P,), X (P, D), R (P, p)) of every waiting sample, for saving."""
        if not self.items:
            return np.zeros(0, np.int64), np.zeros((0, n_features)), np.zeros((0, n_outputs))
        keys = sorted(self.items)
        experts = np.concatenate([np.full(len(self.items[c][0]), c) for c in keys])
        X = np.concatenate([self.items[c][0] for c in keys])
        R = np.concatenate([self.items[c][1] for c in keys])
        return experts.astype(np.int64), X, R

    @classmethod
    def from_arrays(cls, num_inducing, experts, X, R) -> PendingSamples:
        out = cls(num_inducing)
        for c in np.unique(experts):
            mask = experts == c
            out.items[int(c)] = (X[mask], R[mask])
        return out
