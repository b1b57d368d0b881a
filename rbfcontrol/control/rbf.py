"""Gaussian RBF layers and the GL-structured approximators of D_x, C_x, G_x (eqs. 10-15).

A layer of l Gaussian nodes maps an input u (dimension m) to activations in (0, 1]:

``φ_i(u) = exp(-‖u - c_i‖² / (2 b_i²))``, i = 1..l,

with centres c_i and widths b_i (the same units as u: rad for q, rad/s for q̇). Every element of a
learned matrix is a weight vector times the activations (eqs. 10-12); in the GL notation of Ge & Lee
(eqs. 13-15) ``[{Ŵ}ᵀ • {Φ}]`` is the matrix of those element-wise products. All elements share one
layer here (the paper's ξ_kj are one set of Gaussians; docs/paper.md), so an approximator is a weight
array ``W`` of shape (rows, cols, l) and ``M̂ = W · φ(u)``.

Centre rules (:func:`centres`): ``line`` puts the l centres on the diagonal of a box, each input
taking the same l equally spaced values (the textbook code's ``c = [-1.5 ... 1.5]`` for every input);
``grid`` is the full tensor grid of ``nodes`` values per input (l = nodes^m); ``path`` takes l of the
samples of the reference path's inverse kinematics, spread by farthest-point sampling; ``path_grid`` is the
tensor grid of ``nodes`` values per input over the bounding box of those samples, widened by ``margin`` (the
region the run visits, as an identification grid); ``kmeans`` clusters those samples into l groups (k-means,
seeded: :func:`kmeans_centres`), so that the nodes sit where the run spends its time and not only where its path
reaches farthest; ``given`` takes them from the scenario. Width rules:
``fixed`` b, or ``spacing``: b = factor × the median distance from a centre to its nearest neighbour.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..errors import InputError

FloatArray = npt.NDArray[np.float64]


@dataclass
class GaussianLayer:
    """l Gaussian nodes on an m-dimensional input.

    Attributes:
        centres: (l, m) node centres, in the input's units.
        widths: (l,) node widths b_i > 0, in the input's units.
    """

    centres: FloatArray
    widths: FloatArray

    def __post_init__(self) -> None:
        self.centres = np.atleast_2d(np.asarray(self.centres, dtype=float))
        self.widths = np.broadcast_to(np.asarray(self.widths, dtype=float), (self.centres.shape[0],)).copy()
        if not (np.all(np.isfinite(self.centres)) and np.all(np.isfinite(self.widths))):
            raise InputError("RBF centres and widths must be finite", key="controller.rbf")
        if np.any(self.widths <= 0):
            raise InputError(f"RBF widths must be > 0, got min {self.widths.min():g}", key="controller.rbf")
        with np.errstate(over="ignore", divide="ignore", under="ignore"):  # b² beyond a float's range: checked next
            self.neg_half_inv_b2 = -0.5 / self.widths**2
        if not np.all(np.isfinite(self.neg_half_inv_b2)):
            raise InputError(f"RBF widths must be > 0 with a finite 1/b², got min {self.widths.min():g}",
                             key="controller.rbf")

    @property
    def size(self) -> int:
        """Number of nodes l."""
        return int(self.centres.shape[0])

    @property
    def dim(self) -> int:
        """Input dimension m."""
        return int(self.centres.shape[1])

    def __call__(self, u: FloatArray) -> FloatArray:
        """Activations φ(u) (l,), each in (0, 1], 1 exactly at its centre."""
        diff = self.centres - u  # eq. 10-12 basis
        return np.exp(np.einsum("ij,ij->i", diff, diff) * self.neg_half_inv_b2)


KMEANS_SEED = 0  #: [-] the seed of k-means++'s initial centres: the same samples give the same centres
#: [-] Lloyd iterations: on ur5-excite's and panda-excite's 6001 path samples the centres stop moving within 30
#: iterations for 16 nodes and within 50 for 64 (they match 200 iterations' exactly; after 20 they are still up to
#: 0.037 rad off)
KMEANS_ITERATIONS = 50


def centres(rule: str, *, nodes: int, low: FloatArray | None = None, high: FloatArray | None = None,
            samples: FloatArray | None = None, given: FloatArray | None = None, margin: float = 0.0,
            nodes_key: str = "controller.rbf.nodes") -> FloatArray:
    """Node centres (l, m) by ``rule`` (module docstring); ``nodes_key`` names the key of ``nodes`` in a refusal."""
    if rule in ("line", "grid"):
        if low is None or high is None:
            raise InputError(f"centre rule {rule!r} needs a box (low, high)", key="controller.rbf")
        if rule == "line":
            return np.linspace(low, high, nodes)
        axes = [np.linspace(lo, hi, nodes) for lo, hi in zip(low, high, strict=True)]
        return np.array(list(itertools.product(*axes)))
    if rule == "path":
        if samples is None:
            raise InputError("centre rule 'path' needs samples of the path", key="controller.rbf")
        return farthest_points(np.asarray(samples, dtype=float), nodes)
    if rule == "kmeans":
        if samples is None:
            raise InputError("centre rule 'kmeans' needs samples of the path", key="controller.rbf.centres")
        return kmeans_centres(samples, nodes, nodes_key=nodes_key)
    if rule == "path_grid":
        if samples is None:
            raise InputError("centre rule 'path_grid' needs samples of the path", key="controller.rbf")
        points = np.asarray(samples, dtype=float)
        axes = [np.linspace(lo - margin, hi + margin, nodes) for lo, hi in zip(points.min(axis=0), points.max(axis=0),
                                                                              strict=True)]
        return np.array(list(itertools.product(*axes)))
    if rule == "given":
        if given is None:
            raise InputError("centre rule 'given' needs the centres", key="controller.rbf.given_centres")
        return np.asarray(given, dtype=float)
    raise InputError(f"unknown centre rule {rule!r}", key="controller.rbf.centres")


def farthest_points(samples: FloatArray, count: int) -> FloatArray:
    """``count`` rows of ``samples`` spread as far apart as possible: greedy farthest-point sampling
    from the first row (deterministic). Unlike equal time steps it does not stack centres on a path that
    repeats itself (a circle run 30 times), and it covers a path by extent, not by duration."""
    count = min(count, len(samples))
    chosen = [0]
    dist = np.linalg.norm(samples - samples[0], axis=1)
    for _ in range(count - 1):
        nxt = int(np.argmax(dist))
        chosen.append(nxt)
        dist = np.minimum(dist, np.linalg.norm(samples - samples[nxt], axis=1))
    return samples[np.array(chosen)]


def kmeans_centres(samples: FloatArray, count: int, *, seed: int = KMEANS_SEED,
                   nodes_key: str = "controller.rbf.nodes") -> FloatArray:
    """``count`` centres (count, m) of the ``samples`` (N, m) by k-means (SciPy's ``kmeans2``, k-means++ initial
    centres from ``seed``, :data:`KMEANS_ITERATIONS` Lloyd steps), in the samples' own units (rad, rad/s), as
    :func:`farthest_points` measures them. Every centre is a mean of samples (or a cluster left empty keeps its
    last centre, one such mean or the sample k-means++ drew), so it lies in their convex hull, inside their box.

    Raises:
        InputError: the samples are not a finite (N, m) array (key ``controller.rbf.centres``), or ``count`` is
            not a whole number from 1 to the number of distinct samples (key ``nodes_key``).
    """
    import warnings

    from scipy.cluster.vq import kmeans2

    points = np.asarray(samples, dtype=float)
    if points.ndim != 2 or not points.size or not np.all(np.isfinite(points)):
        raise InputError(f"k-means needs a finite (N, m) array of path samples, got shape {points.shape}",
                         key="controller.rbf.centres")
    distinct = len(np.unique(points, axis=0))
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or not 1 <= count <= distinct:
        raise InputError(f"k-means takes 1 to {distinct} nodes (the distinct samples of the planned path), "
                         f"got {count!r}", key=nodes_key)
    with warnings.catch_warnings():  # an empty cluster keeps its initial centre (a sample): not worth a warning
        warnings.simplefilter("ignore")
        found, _ = kmeans2(points, int(count), iter=KMEANS_ITERATIONS, minit="++", seed=seed, missing="warn")
    return np.asarray(found, dtype=float)


def widths(rule: str, centre_array: FloatArray, *, width: float = 10.0, factor: float = 1.0) -> FloatArray:
    """Node widths (l,): ``fixed`` (= ``width``) or ``spacing`` (= ``factor`` × median nearest-centre
    distance, falling back to ``width`` for a single node)."""
    count = centre_array.shape[0]
    if rule == "fixed" or count < 2:
        return np.full(count, float(width))
    if rule == "spacing":
        dist = np.linalg.norm(centre_array[:, None, :] - centre_array[None, :, :], axis=-1)
        np.fill_diagonal(dist, np.inf)
        spacing = float(np.median(dist.min(axis=1)))
        if spacing <= 0:
            raise InputError("RBF centres coincide: cannot derive widths from their spacing",
                             key="controller.rbf.width_rule")
        return np.full(count, factor * spacing)
    raise InputError(f"unknown width rule {rule!r}", key="controller.rbf.width_rule")


class GLApproximator:
    """A matrix-valued function ``M̂(u) = [{Ŵ}ᵀ • {Φ(u)}]`` (eqs. 13-15) with weights (rows, cols, l).

    ``rows × cols`` weight vectors of length l, one per matrix element, on a shared layer.
    """

    def __init__(self, layer: GaussianLayer, shape: tuple[int, ...], weights: FloatArray | None = None) -> None:
        self.layer = layer
        self.shape = shape
        self.weights = np.zeros((*shape, layer.size)) if weights is None else np.array(weights, dtype=float)
        if self.weights.shape != (*shape, layer.size):
            raise InputError(f"initial weights must have shape {(*shape, layer.size)}, got "
                             f"{self.weights.shape}", key="controller.rbf")

    def value(self, phi: FloatArray) -> FloatArray:
        """M̂ for precomputed activations ``phi`` (l,)."""
        return self.weights @ phi

    def __call__(self, u: FloatArray) -> FloatArray:
        return self.value(self.layer(u))
