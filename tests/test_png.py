"""The figures' PNG writer (rbfcontrol/app/png.py) against Pillow's reader and matplotlib's own savefig."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from PIL import Image

from rbfcontrol.app import plots
from rbfcontrol.app.png import png_bytes, write_png


def test_pillow_reads_back_every_pixel_and_the_resolution(rng: np.random.Generator, tmp_path: Path) -> None:
    rgb = rng.integers(0, 256, (37, 53, 3), dtype=np.uint8)  # odd sizes, no structure to hide a row shift
    rgb[:, :7] = 255  # and a flat band, as a plot has
    path = write_png(tmp_path / "image.png", rgb, dpi=120.0)
    with Image.open(path) as image:
        assert image.format == "PNG" and image.mode == "RGB" and image.size == (53, 37)
        np.testing.assert_array_equal(np.asarray(image), rgb)
        assert image.info["dpi"] == pytest.approx((120.0, 120.0), abs=0.02)  # whole pixels per metre


def test_a_view_of_rgba_pixels_is_written_as_its_rgb(rng: np.random.Generator) -> None:
    rgba = rng.integers(0, 256, (20, 30, 4), dtype=np.uint8)
    with Image.open(io.BytesIO(png_bytes(rgba[:, :, :3], dpi=100.0))) as image:
        np.testing.assert_array_equal(np.asarray(image), rgba[:, :, :3])


def test_only_8_bit_rgb_is_accepted() -> None:
    with pytest.raises(ValueError, match="8-bit RGB"):
        png_bytes(np.zeros((4, 4, 4), dtype=np.uint8), dpi=100.0)
    with pytest.raises(ValueError, match="8-bit RGB"):
        png_bytes(np.zeros((4, 4, 3)), dpi=100.0)


def test_a_figure_has_the_pixels_savefig_writes(tmp_path: Path) -> None:
    t = np.linspace(0.0, 10.0, 5000)

    def figure() -> plt.Figure:
        fig, ax = plt.subplots(figsize=(6, 3))
        ax.plot(t, np.sin(3.0 * t), label="impedance $x_d$")
        ax.set_xlabel("t [s]")
        ax.legend()
        return fig

    ours = plots._save(figure(), tmp_path / "ours.png")
    theirs = figure()
    theirs.savefig(tmp_path / "theirs.png", dpi=plots.DPI)
    plt.close(theirs)
    with Image.open(ours) as a, Image.open(tmp_path / "theirs.png") as b:
        assert a.size == b.size
        np.testing.assert_array_equal(np.asarray(a.convert("RGB")), np.asarray(b.convert("RGB")))


def test_figs_3_and_4_drawn_on_one_figure_have_the_pixels_of_figures_of_their_own(tmp_path: Path) -> None:
    t = np.arange(0.0, 4.0, 1e-3)
    x_c = np.c_[1.0 + 0.2 * np.cos(np.pi * t), 1.0 + 0.2 * np.sin(np.pi * t), 0.05 * t]
    x_d = x_c.copy()
    x_d[:, 0] = np.minimum(x_c[:, 0], 1.1)  # the wall holds x_d where x_c goes through it
    log = {"t": t, "x_c": x_c, "x_d": x_d, "x": x_d + 2e-3 * np.sin(7.0 * t)[:, None]}
    meta = {"scenario": "s", "controller": "rbf"}
    pair = plots.figs3_and_4(log, meta, tmp_path / "pair3.png", tmp_path / "pair4.png")
    alone = [plots.fig3_impedance_vs_actual(log, meta, tmp_path / "alone3.png"),
             plots.fig4_reference_vs_actual(log, meta, tmp_path / "alone4.png")]
    for mine, theirs in zip(pair, alone, strict=True):
        with Image.open(mine) as a, Image.open(theirs) as b:
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=mine.name)
