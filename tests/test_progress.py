import numpy as np
import pytest

from shapegrasp._progress import progress_bar
from shapegrasp.library import ShapeLibrary


def test_without_a_terminal_each_step_is_two_short_lines(capsys):
    with progress_bar(True, total=3, desc="fit", unit="class") as bar:
        for _ in range(3):
            bar.update(1)
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2
    assert err[0] == "shapegrasp: fit 3 classes ..."
    assert err[1].startswith("shapegrasp: fit done in ") and err[1].endswith(" s")
    assert "\r" not in "".join(err)


def test_quiet_is_silent(capsys):
    with progress_bar(False, total=3, desc="fit", unit="class") as bar:
        bar.update(3)
    assert capsys.readouterr().err == ""


def test_library_fit_reports_its_slow_steps(capsys):
    rng = np.random.default_rng(0)
    t = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    shapes = []
    for k in range(2):
        for _ in range(4):
            r = 1 + 0.3 * np.cos((3 + 2 * k) * t) + 0.01 * rng.standard_normal(60)
            shapes.append(np.column_stack([r * np.cos(t), r * np.sin(t)]) * 50)
    labels = ["a"] * 4 + ["b"] * 4
    ShapeLibrary(model="paper", partial_temperature=1.0).fit(shapes, labels, progress=True)
    err = capsys.readouterr().err
    assert "shapegrasp: fit 2 classes ..." in err
    assert "shapegrasp: calibrate posteriors 2 inner folds ..." in err
    assert err.count("done in") == 2
    # the default kernel library has no full temperature to fit: it chooses its bandwidth
    ShapeLibrary(partial_temperature=1.0).fit(shapes, labels, progress=True)
    err = capsys.readouterr().err
    assert "calibrate posteriors" not in err
    assert "shapegrasp: choose the kernel bandwidth 4 held-out shapes ..." in err
    assert "shapegrasp: calibrate the open-world test 1 step ..." in err
    assert err.count("done in") == 3


def test_a_step_that_fails_is_not_said_done(capsys):
    # the closing line was printed in a finally: "done in 0.0 s", then the error
    with pytest.raises(ValueError):
        with progress_bar(True, total=3, desc="segment the image"):
            raise ValueError("bad option")
    with pytest.raises(KeyboardInterrupt):
        with progress_bar(True, total=None, desc="calibrate posteriors"):
            raise KeyboardInterrupt
    err = capsys.readouterr().err
    assert "done" not in err
    assert "segment the image stopped by an error after" in err
    assert "calibrate posteriors interrupted after" in err
