import imageio.v3 as iio
import numpy as np
import pytest

from dempref.cli import main
from dempref.errors import InputError
from dempref.util.media import write_frames


@pytest.mark.parametrize("suffix", ["png", "gif", "mp4"])
def test_render_writes_a_picture_of_the_trajectory(tmp_path, suffix, capsys):
    out = tmp_path / f"driver.{suffix}"
    assert main(["render", "--domain", "driver", "--random", "3", "--out", str(out)]) == 0
    assert "features: lane=" in capsys.readouterr().out
    frames = iio.imread(out, index=None) if suffix != "png" else iio.imread(out)[None]
    assert frames.shape[0] == (1 if suffix == "png" else 51)
    assert frames.std() > 5  # not a blank picture


def test_render_rejects_bad_params_and_formats(tmp_path, capsys):
    assert (
        main(["render", "--domain", "lds", "--params", "1,2", "--out", str(tmp_path / "x.gif")])
        == 2
    )
    assert "must have 15 values" in capsys.readouterr().err
    with pytest.raises(InputError, match="must end in"):
        write_frames([np.zeros((4, 4, 3), np.uint8)], tmp_path / "x.jpg", fps=10)
    with pytest.raises(InputError, match="no frames"):
        write_frames([], tmp_path / "x.gif", fps=10)
