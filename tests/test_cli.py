import subprocess
import sys
from pathlib import Path

import pytest

from texrel.cli import main

SCENE = Path(__file__).parents[1] / "scenes" / "workcell.toml"


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "texrel.cli", *args], capture_output=True, text=True, timeout=120
    )


def test_check_cell_reports_a_usable_default_cell(capsys):
    assert main(["check-cell", "--scene", str(SCENE)]) == 0
    out = capsys.readouterr().out
    assert "cell usable: yes" in out and "workspace:" in out and "kinect3" in out


def test_check_cell_exits_1_on_an_unusable_cell(tmp_path, capsys):
    path = tmp_path / "cell.toml"
    path.write_text(SCENE.read_text().replace("position = [0.0, -0.44]", "position = [0.0, 0.0]"))
    assert main(["check-cell", "--scene", str(path)]) == 1
    assert "overlaps the workspace" in capsys.readouterr().out


def test_a_bad_file_gives_one_line_and_exit_2(tmp_path):
    path = tmp_path / "cell.toml"
    path.write_text(SCENE.read_text().replace("fx = 580.0", "fx = 0.0", 1))
    result = run("check-cell", "--scene", str(path))
    assert result.returncode == 2
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr
    assert f"{path}: heads[0].kinect.fx: must be > 0, got 0.0" in lines[0]


@pytest.mark.parametrize("args", [["--help"], ["check-cell", "--help"]])
def test_help(args):
    result = run(*args)
    assert result.returncode == 0 and "usage: texrel" in result.stdout
