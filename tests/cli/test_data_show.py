"""``mesh data show``: PNG and GIF of a recorded trial, sized by ``--scale``, captioned with trial, step, score."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from mesh.cli import main
from mesh.env.render import caption_layout

TRIAL = "cramped_room-train-3"  # 1204 steps, 22 soups, recorded score 110


def _show(args, capsys) -> str:
    with pytest.raises(SystemExit) as stop:
        main(["data", "show", TRIAL, *args])
    out, err = capsys.readouterr()
    assert stop.value.code == 0, err
    return out


def test_png_scale_and_caption(tmp_path, capsys):
    sizes = {}
    for scale in (32, 48):
        path = tmp_path / f"s{scale}.png"
        _show(["--step", "1204", "--png", str(path), "--scale", str(scale)], capsys)
        fit = caption_layout([f"{TRIAL}  step 1204  score 110"], 5 * scale, scale)
        with Image.open(path) as img:
            sizes[scale] = img.size
            assert img.size == (5 * scale, 4 * scale + fit.band)
            band = np.asarray(img.convert("L"))[4 * scale + 2:]
            assert (band < 160).any() and not (band[:, -1] < 160).any()  # text, none at the right edge
        assert any("score 110" in line for line in fit.lines[0])  # the final recorded score is shown
    assert sizes[48][0] == 5 * 48 and sizes[32][0] == 5 * 32


def test_gif_scale(tmp_path, capsys):
    path = tmp_path / "t.gif"
    out = _show(["--gif", str(path), "--start", "100", "--stop", "130", "--stride", "10", "--scale", "24"], capsys)
    assert out.rstrip().endswith("(3 frames)")
    with Image.open(path) as gif:
        assert gif.n_frames == 3 and gif.width == 5 * 24
