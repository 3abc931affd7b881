"""Bad paths and values given to the .mat converter and to demos.load: one clear
line naming the value, exit code 2 from the CLI, no traceback."""

import re
import subprocess
import sys

import numpy as np
import pytest
from scipy.io import savemat

import jaxnav.demos as demos
from jaxnav.demos import mat
from jaxnav.demos.mcap_io import DemoFileError, DemoFileNotFoundError, read_recording


@pytest.fixture
def good_mat(tmp_path):
    p = tmp_path / "rows.mat"
    savemat(p, {"data": np.ones((3, 60))})
    return p


def run_cli(capsys, *args):
    rc = mat.main([str(a) for a in args])
    err = capsys.readouterr().err
    return rc, err


def test_mat_cli_converts_good_input(capsys, tmp_path, good_mat):
    rc = mat.main([str(good_mat), str(tmp_path / "out.mcap")])
    assert rc == 0 and "wrote 3 transitions" in capsys.readouterr().out
    assert read_recording(tmp_path / "out.mcap").message_count == 3 * 10  # 10 per row


def test_mat_cli_missing_input(capsys, tmp_path):
    rc, err = run_cli(capsys, tmp_path / "nope.mat", tmp_path / "out.mcap")
    assert rc == 2 and err == f"error: {tmp_path / 'nope.mat'}: no such file\n"
    assert not (tmp_path / "out.mcap").exists()


def test_mat_cli_input_is_a_directory(capsys, tmp_path):
    rc, err = run_cli(capsys, tmp_path, tmp_path / "out.mcap")
    assert rc == 2 and err == f"error: {tmp_path}: is a directory, not a .mat file\n"


def test_mat_cli_input_is_not_a_mat_file(capsys, tmp_path):
    junk = tmp_path / "junk.mat"
    junk.write_bytes(b"this is not MATLAB data\n" * 20)
    rc, err = run_cli(capsys, junk, tmp_path / "out.mcap")
    assert rc == 2 and err.startswith(f"error: {junk}: not a readable MATLAB .mat file")
    assert err.count("\n") == 1 and not (tmp_path / "out.mcap").exists()


@pytest.mark.parametrize("table,message", [
    ({"data": np.zeros((4, 59))}, r"'data' has shape \(4, 59\), expected \(N, 60\)"),
    ({"x": np.zeros((4, 60))}, r"no variable 'data' \(has \['x'\]\)"),
    ({"data": np.full((4, 60), np.nan)}, r"'data' holds NaN or inf values"),
])
def test_mat_cli_input_with_wrong_contents(capsys, tmp_path, table, message):
    p = tmp_path / "bad.mat"
    savemat(p, table)
    rc, err = run_cli(capsys, p, tmp_path / "out.mcap")
    assert rc == 2 and err.count("\n") == 1
    assert re.search(rf"^error: .*bad\.mat: {message}", err)


def test_mat_cli_output_is_a_directory(capsys, tmp_path, good_mat):
    rc, err = run_cli(capsys, good_mat, tmp_path)
    assert rc == 2 and err.startswith(f"error: {tmp_path}: is a directory; give the output "
                                      f"file's name, e.g. {tmp_path / 'human.mcap'}")


def test_mat_cli_output_not_named_mcap(capsys, tmp_path, good_mat):
    rc, err = run_cli(capsys, good_mat, tmp_path / "out.mat")
    assert rc == 2 and "out.mat: the output is an MCAP recording; name it *.mcap" in err
    assert not (tmp_path / "out.mat").exists()


def test_mat_cli_output_is_the_input(capsys, tmp_path):
    p = tmp_path / "both.mcap"
    savemat(p, {"data": np.ones((3, 60))}, appendmat=False)
    before = p.read_bytes()
    rc, err = run_cli(capsys, p, p)
    assert rc == 2 and f"{p}: is the input file itself" in err and p.read_bytes() == before


def test_mat_cli_output_cannot_be_written(capsys, tmp_path, good_mat):
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    out = blocker / "out.mcap"  # a directory that is a file
    rc, err = run_cli(capsys, good_mat, out)
    assert rc == 2 and err.startswith(f"error: {out}: cannot write: ") and err.count("\n") == 1


def test_mat_cli_unknown_env(capsys, tmp_path, good_mat):
    """--env takes its choices from the registry: argparse names the value and the valid ones."""
    with pytest.raises(SystemExit) as exit_info:
        run_cli(capsys, good_mat, tmp_path / "out.mcap", "--env", "nowhere")
    err = capsys.readouterr().err
    assert exit_info.value.code == 2
    assert "argument --env: invalid choice: 'nowhere' (choose from " in err and "'corridor'" in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out.mcap").exists()


def test_mat_cli_as_a_program(tmp_path):
    """The real command line: exit status 2 and one line, no traceback."""
    r = subprocess.run([sys.executable, "-m", "jaxnav.demos.mat", str(tmp_path / "nope.mat"),
                        str(tmp_path / "o.mcap")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines()[-1] == f"error: {tmp_path / 'nope.mat'}: no such file"


# ----------------------------------------------------------------------------- load()
def test_load_missing_file_names_it_before_touching_the_env(tmp_path):
    missing = tmp_path / "gone.mcap"
    with pytest.raises(DemoFileNotFoundError, match=rf"^{missing}: no such demonstration file$"):
        demos.load(missing, env=None)  # the env is not needed to find out
    assert issubclass(DemoFileNotFoundError, FileNotFoundError)
    assert issubclass(DemoFileNotFoundError, ValueError)


def test_load_directory_without_recordings(tmp_path):
    with pytest.raises(DemoFileError, match=rf"^{tmp_path}: directory holds no \.mcap file$"):
        demos.load(tmp_path, env=None)


def test_load_of_no_paths():
    with pytest.raises(ValueError, match="at least one demonstration file"):
        demos.load([], env=None)


def test_sqlite_rosbag_is_named_as_such(tmp_path):
    db3 = tmp_path / "bag_0.db3"
    db3.write_bytes(b"SQLite format 3\x00" + bytes(100))
    with pytest.raises(DemoFileError, match=r"bag_0\.db3: a rosbag2 SQLite \(\.db3\) file, not "
                                            r"MCAP; convert it with `ros2 bag convert`"):
        read_recording(db3)


def test_demo_writer_bad_output_paths(tmp_path):
    from jaxnav.demos.mcap_io import DemoWriter

    with pytest.raises(DemoFileError, match=rf"^{tmp_path}: is a directory"):
        DemoWriter(tmp_path, "corridor")
    (tmp_path / "f").write_text("x")
    with pytest.raises(DemoFileError, match=r"f/x\.mcap: cannot write: "):
        DemoWriter(tmp_path / "f" / "x.mcap", "corridor")
