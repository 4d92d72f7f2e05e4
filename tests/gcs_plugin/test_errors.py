"""The project's exception tree: every package's base is a DronePaintError, and
DRONEPAINT_ERRORS catches them all in an `except` clause (which ignores ABC registration)."""

from __future__ import annotations

import pytest

from gcs_plugin.cli.main import main
from gcs_plugin.errors import DRONEPAINT_ERRORS, DronePaintError, LinkTimeout
from gesture.errors import LandmarkError
from mission.errors import DrawingError, SeparationError
from sim_harness.errors import SimConfigError


@pytest.mark.parametrize(
    "exc",
    [
        DrawingError("x"),
        SeparationError("y"),
        LandmarkError("z"),
        SimConfigError("w"),
        LinkTimeout("px4:1", "connect", 3.0),
    ],
)
def test_every_package_error_is_caught_by_the_project_tuple(exc: Exception) -> None:
    assert isinstance(exc, DronePaintError)
    with pytest.raises(type(exc)):
        try:
            raise exc
        except DRONEPAINT_ERRORS as caught:
            assert caught is exc
            raise


def test_link_errors_name_vehicle_and_step() -> None:
    err = LinkTimeout("px4:3", "upload mission", 12.5)
    assert "px4:3" in str(err) and "upload mission" in str(err) and "12.5" in str(err)


def test_cli_maps_a_plan_error_to_exit_2(tmp_path, capsys) -> None:
    bad = tmp_path / "drawing.json"
    bad.write_text(
        '{"image_size_px": [640, 480], "strokes": [{"t_s": [0], "points_px": [[1, 2]]}]}'
    )
    code = main(
        ["plan", str(bad), "--origin", "47.397742,8.545594,488", "--out", str(tmp_path / "out")]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert "error" in err and "stroke" in err.lower()
    assert not (tmp_path / "out").exists()
