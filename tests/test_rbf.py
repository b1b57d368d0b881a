"""Gaussian RBF layers and GL approximators (eqs. 10-15): activations in (0, 1], exactly 1 at a centre,
the compiled kernel agreeing with the NumPy layer, the centre and width rules, bad options refused."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from rbfcontrol.control.kernels import gaussian_activations
from rbfcontrol.control.networks import RBFNetworks
from rbfcontrol.control.rbf import GaussianLayer, GLApproximator, centres, widths
from rbfcontrol.errors import InputError

KERNEL_TOL = 1e-13  # [-] the kernel and the layer differ by round-off in the exponent x only: exp(x) then
#                     differs by |x| × 2.2e-16 relative, and |x| reaches ~100 for the far nodes here
N_INPUTS = 200  # random inputs per property


def _random_layer(rng: np.random.Generator, nodes: int = 9, dim: int = 3) -> GaussianLayer:
    return GaussianLayer(rng.uniform(-1.5, 1.5, (nodes, dim)), rng.uniform(0.3, 3.0, nodes))


def test_activations_lie_in_the_half_open_unit_interval(rng: np.random.Generator) -> None:
    layer = _random_layer(rng)
    for _ in range(N_INPUTS):
        phi = layer(rng.uniform(-3.0, 3.0, layer.dim))  # within a few widths: no underflow to 0
        assert phi.shape == (layer.size,)
        assert np.all(phi > 0.0) and np.all(phi <= 1.0)


def test_activation_is_exactly_one_at_its_centre(rng: np.random.Generator) -> None:
    layer = _random_layer(rng)
    out = np.empty(layer.size)
    for i, centre in enumerate(layer.centres):
        assert layer(centre)[i] == 1.0
        gaussian_activations(layer.centres, layer.neg_half_inv_b2, centre, out)
        assert out[i] == 1.0


def test_activation_is_the_gaussian_of_the_distance_to_the_centre(rng: np.random.Generator) -> None:
    layer = _random_layer(rng)
    u = rng.uniform(-2.0, 2.0, layer.dim)
    pairs = zip(layer.centres, layer.widths, strict=True)
    by_hand = np.array([np.exp(-np.sum((u - c) ** 2) / (2.0 * b**2)) for c, b in pairs])
    np.testing.assert_allclose(layer(u), by_hand, rtol=1e-14)


def test_activation_falls_with_the_distance_from_the_centre(rng: np.random.Generator) -> None:
    layer = GaussianLayer(np.zeros((1, 4)), np.array([0.7]))
    direction = rng.normal(size=4)
    direction /= np.linalg.norm(direction)
    values = [float(layer(s * direction)[0]) for s in np.linspace(0.0, 3.0, 31)]
    assert values[0] == 1.0 and np.all(np.diff(values) < 0.0)


def test_compiled_kernel_and_numpy_layer_agree(rng: np.random.Generator) -> None:
    for dim in (3, 6):
        layer = _random_layer(rng, nodes=11, dim=dim)
        out = np.empty(layer.size)
        for _ in range(N_INPUTS // 4):
            u = rng.uniform(-3.0, 3.0, dim)
            gaussian_activations(layer.centres, layer.neg_half_inv_b2, u, out)
            np.testing.assert_allclose(out, layer(u), rtol=KERNEL_TOL, atol=0.0)


def test_textbook_width_of_ten_makes_every_activation_nearly_one() -> None:
    """NOTES.md: with b = 10 on the ±1.5 box every Gaussian is ≈ 1 (the network is an adaptive
    constant): the smallest activation over the box corners is exp(-(3² · 3)/(2·10²)) ≈ 0.87."""
    box = np.full(3, 1.5)  # [rad]
    layer = GaussianLayer(centres("line", nodes=7, low=-box, high=box), np.array(10.0))
    corner = np.array([1.5, -1.5, 1.5])
    assert layer(corner).min() >= np.exp(-(3.0**2 * 3) / (2 * 10.0**2)) - 1e-15
    assert layer(corner).min() > 0.85


# --- centre and width rules ------------------------------------------------------------------------
def test_line_centres_put_equal_values_on_every_input() -> None:
    c = centres("line", nodes=7, low=np.full(3, -1.5), high=np.full(3, 1.5))
    assert c.shape == (7, 3)
    np.testing.assert_allclose(c, np.repeat(np.linspace(-1.5, 1.5, 7)[:, None], 3, axis=1))


def test_grid_centres_are_the_full_tensor_grid() -> None:
    c = centres("grid", nodes=3, low=np.array([-1.0, 0.0]), high=np.array([1.0, 2.0]))
    assert c.shape == (9, 2)
    assert {tuple(row) for row in c} == {(a, b) for a in (-1.0, 0.0, 1.0) for b in (0.0, 1.0, 2.0)}


def test_path_centres_are_distinct_samples_of_the_path(rng: np.random.Generator) -> None:
    samples = rng.normal(size=(101, 3))
    c = centres("path", nodes=5, samples=samples)
    assert c.shape == (5, 3)
    rows = [int(np.flatnonzero((samples == centre).all(axis=1))[0]) for centre in c]  # each is a sample
    assert len(set(rows)) == 5


def test_path_centres_do_not_stack_on_a_path_that_repeats_itself() -> None:
    """A circle run three times: the centres spread over the circle instead of repeating it."""
    angle = np.linspace(0.0, 3 * 2 * np.pi, 3 * 60, endpoint=False)
    samples = np.column_stack((np.cos(angle), np.sin(angle), np.zeros_like(angle)))
    c = centres("path", nodes=6, samples=samples)
    gaps = np.linalg.norm(c[:, None, :] - c[None, :, :], axis=-1)[np.triu_indices(6, 1)]
    assert gaps.min() > 0.5  # [m] on the unit circle; six equally spaced points are 1.0 apart


def test_given_centres_are_taken_as_given(rng: np.random.Generator) -> None:
    given = rng.normal(size=(4, 6))
    np.testing.assert_array_equal(centres("given", nodes=99, given=given), given)


def test_spacing_width_is_the_factor_times_the_median_nearest_centre_distance() -> None:
    c = np.array([[0.0], [1.0], [3.0], [6.0]])  # nearest distances 1, 1, 2, 3: median 1.5
    np.testing.assert_allclose(widths("spacing", c, factor=2.0), np.full(4, 3.0))
    np.testing.assert_allclose(widths("fixed", c, width=0.25), np.full(4, 0.25))


@pytest.mark.parametrize(("call", "match"), [
    (lambda: centres("hexagonal", nodes=3, low=np.zeros(2), high=np.ones(2)),
     "unknown centre rule 'hexagonal'"),
    (lambda: centres("line", nodes=3), "needs a box"),
    (lambda: centres("path", nodes=3), "needs samples"),
    (lambda: centres("given", nodes=3), "needs the centres"),
    (lambda: widths("adaptive", np.zeros((3, 2))), "unknown width rule 'adaptive'"),
    (lambda: widths("spacing", np.zeros((3, 2))), "centres coincide"),
], ids=["unknown centre rule", "line without box", "path without samples", "given without centres",
        "unknown width rule", "coinciding centres"])
def test_bad_centre_or_width_rule_is_refused_naming_it(call: Callable[[], object], match: str) -> None:
    with pytest.raises(InputError, match=match) as info:
        call()
    assert info.value.key is not None and info.value.key.startswith("controller.rbf")


@pytest.mark.parametrize("width", [0.0, -1.0, np.nan, np.inf])
def test_layer_with_a_non_positive_or_non_finite_width_is_refused(width: float) -> None:
    with pytest.raises(InputError, match=r"controller\.rbf"):
        GaussianLayer(np.zeros((2, 3)), np.array([1.0, width]))


def test_layer_with_a_nan_centre_is_refused() -> None:
    with pytest.raises(InputError, match="finite"):
        GaussianLayer(np.array([[0.0, np.nan, 0.0]]), np.array([1.0]))


# --- GL approximators ------------------------------------------------------------------------------
def test_gl_approximator_is_the_weights_times_the_activations(rng: np.random.Generator) -> None:
    """Eq. (13): each element m̂_kj = Ŵ_kjᵀ φ(u)."""
    layer = _random_layer(rng)
    weights = rng.normal(size=(3, 3, layer.size))
    approx = GLApproximator(layer, (3, 3), weights)
    u = rng.normal(size=3)
    phi = layer(u)
    by_hand = np.array([[weights[k, j] @ phi for j in range(3)] for k in range(3)])
    np.testing.assert_allclose(approx(u), by_hand, rtol=1e-14)


def test_gl_approximator_with_weights_of_the_wrong_shape_is_refused(rng: np.random.Generator) -> None:
    layer = _random_layer(rng, nodes=4)
    with pytest.raises(InputError, match=r"shape \(3, 3, 4\), got \(3, 3, 5\)"):
        GLApproximator(layer, (3, 3), np.zeros((3, 3, 5)))


def test_networks_view_one_flat_weight_buffer(rng: np.random.Generator) -> None:
    layer_q, layer_z = _random_layer(rng, nodes=5, dim=3), _random_layer(rng, nodes=4, dim=6)
    nets = RBFNetworks(layer_q, layer_z, rng.normal(size=9 * 5 + 9 * 4 + 3 * 5))
    assert nets.d.weights.shape == (3, 3, 5) and nets.c.weights.shape == (3, 3, 4)
    assert nets.g.weights.shape == (3, 5)
    nets.flat += 1.0  # the approximators see an update of the buffer
    np.testing.assert_array_equal(nets.d.weights.ravel(), nets.flat[:45])
    np.testing.assert_array_equal(nets.c.weights.ravel(), nets.flat[45:81])
    np.testing.assert_array_equal(nets.g.weights.ravel(), nets.flat[81:])
