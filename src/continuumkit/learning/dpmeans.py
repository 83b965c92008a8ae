"""Streaming DP-means partitioning of the input space (Eq. 3.7).

A sample joins the nearest cluster when its distance to that cluster's mean is within the cluster
size lambda, otherwise it opens a new cluster (Kulis & Jordan 2012, in the streaming form of
chapter 3). Within a batch the existing means are held fixed (a new cluster's mean is the sample
that opened it); after the batch every mean becomes the running mean of all samples it was given.

Two conventions exist. Kulis & Jordan compare the *squared* distance with lambda; the dissertation
calls lambda a length ("cluster lengthscale", and bounds the GP lengthscales by 2 lambda). Both are
available through ``distance``: ``"euclidean"`` opens a cluster when |x - mu| > lambda,
``"squared"`` when |x - mu|^2 > lambda. Which one reproduces the published sinc expert count is
measured in the ``ogpoe-sinc`` experiment (see its notes); [`OGPoE`][continuumkit.learning.OGPoE]
defaults to the one that does.
"""

from __future__ import annotations

import numpy as np

from continuumkit._validation import as_float_array, as_int, as_scalar
from continuumkit.params import Estimator

__all__ = ["DISTANCES", "DPMeans", "suggest_lambda"]

DISTANCES = ("euclidean", "squared")


class DPMeans(Estimator):
    """Streaming DP-means clustering.

    Args:
        cluster_size: lambda, a distance in input units (``"euclidean"``) or a squared distance
            (``"squared"``).
        distance: ``"euclidean"`` or ``"squared"`` (see the module docstring).
        max_clusters: no new cluster beyond this many; samples then join the nearest one.

    Examples:
        >>> dp = DPMeans(cluster_size=1.0)
        >>> dp.partial_fit([[0.0], [0.5], [3.0]]).tolist()
        [0, 0, 1]
        >>> dp.cluster_centers_.ravel().tolist()
        [0.25, 3.0]
    """

    def __init__(self, cluster_size: float, distance: str = "euclidean", max_clusters=None):
        self.cluster_size = cluster_size
        self.distance = distance
        self.max_clusters = max_clusters

    def _check(self):
        as_scalar(self.cluster_size, "cluster_size", positive=True)
        if self.distance not in DISTANCES:
            raise ValueError(f"distance must be one of {DISTANCES}, got {self.distance!r}")
        if self.max_clusters is not None:
            as_int(self.max_clusters, "max_clusters", minimum=1)

    @property
    def n_clusters(self) -> int:
        return 0 if not hasattr(self, "cluster_centers_") else len(self.counts_)

    def add_cluster(self, X) -> int:
        """Open one cluster holding all of X (used to initialise from a first batch)."""
        self._check()
        X = as_float_array(X, "X", ndim=2)
        if X.shape[0] == 0:
            raise ValueError("X must contain at least one sample")
        mean = X.mean(axis=0)
        if self.n_clusters == 0:
            self.cluster_centers_ = mean[None, :]
            self.counts_ = np.array([X.shape[0]], dtype=np.int64)
        else:
            self.cluster_centers_ = np.vstack([self.cluster_centers_, mean])
            self.counts_ = np.append(self.counts_, X.shape[0])
        return self.n_clusters - 1

    def _exceeds(self, d2):
        lam = float(self.cluster_size)
        return d2 > lam * lam if self.distance == "euclidean" else d2 > lam

    def partial_fit(self, X) -> np.ndarray:
        """Assign a batch (in order) and update the means; returns the labels (n,)."""
        self._check()
        X = as_float_array(X, "X", ndim=2)
        if self.n_clusters and X.shape[1] != self.cluster_centers_.shape[1]:
            raise ValueError(
                f"X must have {self.cluster_centers_.shape[1]} columns, got {X.shape[1]}"
            )
        centers = [] if self.n_clusters == 0 else list(self.cluster_centers_)
        n_old = len(centers)
        labels = np.empty(X.shape[0], dtype=np.int64)
        for i, x in enumerate(X):
            if centers:
                d2 = np.sum((np.asarray(centers) - x) ** 2, axis=1)
                j = int(np.argmin(d2))
                full = self.max_clusters is not None and len(centers) >= self.max_clusters
                if not self._exceeds(d2[j]) or full:
                    labels[i] = j
                    continue
            centers.append(x.copy())
            labels[i] = len(centers) - 1
        counts = np.zeros(len(centers), dtype=np.int64)
        counts[:n_old] = self.counts_ if n_old else counts[:0]
        centers = np.asarray(centers, dtype=float)
        for j in np.unique(labels):
            xs = X[labels == j]
            n = counts[j]
            centers[j] = (n * centers[j] + xs.sum(axis=0)) / (n + xs.shape[0]) if n else xs.mean(0)
            counts[j] = n + xs.shape[0]
        self.cluster_centers_, self.counts_ = centers, counts
        return labels

    def distances(self, X) -> np.ndarray:
        """Euclidean distances (n, K) from each row of X to each cluster mean."""
        X = as_float_array(X, "X", ndim=2)
        d2 = np.sum((X[:, None, :] - self.cluster_centers_[None, :, :]) ** 2, axis=2)
        return np.sqrt(d2)


def suggest_lambda(X, k: int, sample_size: int = 5000, seed=0) -> float:
    """Initial guess of the cluster size: k-means on a random sample of X, then the average
    cluster radius (mean over clusters of the mean member-to-centre distance), as in chapter 3."""
    from sklearn.cluster import KMeans

    X = as_float_array(X, "X", ndim=2)
    k = as_int(k, "k", minimum=1)
    if X.shape[0] < k:
        raise ValueError(f"X has {X.shape[0]} rows, fewer than k = {k}")
    rng = np.random.default_rng(seed)
    if X.shape[0] > sample_size:
        X = X[rng.choice(X.shape[0], sample_size, replace=False)]
    km = KMeans(n_clusters=k, n_init=3, random_state=int(rng.integers(2**31))).fit(X)
    d = np.linalg.norm(X - km.cluster_centers_[km.labels_], axis=1)
    radii = [d[km.labels_ == j].mean() for j in range(k) if np.any(km.labels_ == j)]
    return float(np.mean(radii))
