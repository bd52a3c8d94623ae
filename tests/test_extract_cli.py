"""``python -m pipeline extract``: --source trees, bad input (exit 2, one line, no output)."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline.__main__ import main as pipeline_main


def _copy_scene(src_root: Path, dest_root: Path, folder: str = "UCY/zara01",
                as_folder: str | None = None) -> Path:
    dest = dest_root / (as_folder or folder)
    shutil.copytree(src_root / folder, dest)
    return dest


def _run(capsys, *args) -> tuple[int, str, str]:
    code = pipeline_main(["extract", *map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err


def _assert_no_output(out: Path, scene_id: str):
    assert not (out / "tracks" / f"{scene_id}.csv").exists()
    assert not (out / "scenes" / scene_id).exists()
    assert not (out / "rerun" / f"tracks_{scene_id}.rrd").exists()
    leftovers = [p for p in out.rglob(f"*{scene_id}*")]
    assert leftovers == [], leftovers


def test_source_tree_reproduces_the_default_build(tmp_path, capsys, ucy_eth_root, extracted_build):
    src = tmp_path / "src"
    _copy_scene(ucy_eth_root, src)
    out = tmp_path / "out"
    code, stdout, _ = _run(capsys, "--source", src, "--out", out, "--no-rerun")
    assert code == 0 and "zara01" in stdout
    # deterministic: same bytes as the registry build
    assert (out / "tracks/zara01.csv").read_bytes() == \
        (extracted_build / "tracks/zara01.csv").read_bytes()
    assert (out / "scenes/zara01/occupancy.png").read_bytes() == \
        (extracted_build / "scenes/zara01/occupancy.png").read_bytes()
    a = json.loads((out / "scenes/zara01/meta.json").read_text())
    b = json.loads((extracted_build / "scenes/zara01/meta.json").read_text())
    a.pop("source"), b.pop("source")
    assert a == b


def test_user_scene_folder_is_discovered(tmp_path, capsys, ucy_eth_root, extracted_build):
    """Any UCY/<name>/ with annotation.vsp + H.txt is a scene (zara conventions by default)."""
    src = tmp_path / "src"
    d = _copy_scene(ucy_eth_root, src, as_folder="UCY/myplaza")
    (d / "map.xml").unlink()  # zara01's map.xml mixes frames; a user scene would not
    _copy_scene(ucy_eth_root, src, "UCY/uni_examples")  # no H: listed as unsupported
    _copy_scene(ucy_eth_root, src, "UCY/students01")  # needs students03's H.txt, absent here
    out = tmp_path / "out"
    code, _, err = _run(capsys, "--source", src, "--out", out, "--no-rerun")
    assert code == 0
    assert "unsupported: UCY/uni_examples" in err
    assert (out / "tracks/myplaza.csv").read_bytes() == \
        (extracted_build / "tracks/zara01.csv").read_bytes()
    un = json.loads((out / "scenes/unsupported.json").read_text())["unsupported"]
    assert list(un) == ["UCY/students01", "UCY/uni_examples"]
    assert "UCY/students03/H.txt" in un["UCY/students01"]


VSP_BREAKERS = {
    # line numbers are 1-based lines of zara01's annotation.vsp
    "wrong point count": (lambda lines: [lines[0], "10 - Num of control points"] + lines[2:], 12),
    "non-numeric field": (lambda lines: lines[:3] + ["218.000000 -12x3.000000 25 90.0 - (2D point)"]
                          + lines[4:], 4),
    "truncated file": (lambda lines: lines[:500], 501),
}


@pytest.mark.parametrize("name", list(VSP_BREAKERS))
def test_malformed_vsp(tmp_path, capsys, ucy_eth_root, name):
    src = tmp_path / "src"
    d = _copy_scene(ucy_eth_root, src)
    breaker, line = VSP_BREAKERS[name]
    lines = (d / "annotation.vsp").read_text().splitlines()
    (d / "annotation.vsp").write_text("\r\n".join(breaker(lines)) + "\r\n")
    out = tmp_path / "out"
    code, _, err = _run(capsys, "--source", src, "--out", out)
    assert code == 2
    msg = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert len(msg) == 1
    assert f"{d / 'annotation.vsp'}:line {line}" in msg[0], msg[0]
    _assert_no_output(out, "zara01")


def test_broken_homography(tmp_path, capsys, ucy_eth_root):
    src = tmp_path / "src"
    d = _copy_scene(ucy_eth_root, src)
    lines = (d / "H.txt").read_text().splitlines()
    (d / "H.txt").write_text("\n".join([lines[0], "0.1 nan-ish 0.2", lines[2]]) + "\n")
    out = tmp_path / "out"
    code, _, err = _run(capsys, "--source", src, "--out", out)
    assert code == 2 and f"{d / 'H.txt'}:line 2" in err
    _assert_no_output(out, "zara01")


def test_missing_file_and_stale_outputs_removed(tmp_path, capsys, ucy_eth_root):
    src = tmp_path / "src"
    d = _copy_scene(ucy_eth_root, src)
    out = tmp_path / "out"
    assert _run(capsys, "--source", src, "--out", out)[0] == 0
    assert (out / "rerun/tracks_zara01.rrd").is_file()
    (d / "H.txt").unlink()
    code, _, err = _run(capsys, "--source", src, "--out", out)
    assert code == 2 and str(d / "H.txt") in err and "missing" in err
    _assert_no_output(out, "zara01")  # the earlier, now unjustified output is gone too


def test_unknown_scene_and_missing_source(tmp_path, capsys):
    code, _, err = _run(capsys, "--scenes", "zara01,atlantis", "--out", tmp_path / "o")
    assert code == 2 and "atlantis" in err
    code, _, err = _run(capsys, "--source", tmp_path / "nowhere", "--out", tmp_path / "o")
    assert code == 2 and "nowhere" in err


def test_cli_subprocess_exit_code_and_help(tmp_path, ucy_eth_root):
    src = tmp_path / "src"
    d = _copy_scene(ucy_eth_root, src)
    (d / "annotation.vsp").write_text("148 - the number of splines\r\n9 - Num\r\n1 2 3\r\n")
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "pipeline", "extract", "--source", str(src),
                        "--out", str(out)], capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1].startswith("error: ")
    assert "annotation.vsp:line 3 (field 'gaze')" in r.stderr
    _assert_no_output(out, "zara01")
    h = subprocess.run([sys.executable, "-m", "pipeline", "extract", "--help"],
                       capture_output=True, text=True)
    assert h.returncode == 0 and "--source" in h.stdout


def test_user_eth_folder_gets_fps_from_the_annotation_step(tmp_path, capsys, ucy_eth_root,
                                                          extracted_build):
    """An unknown ETH/<name>/ folder: fps = obsmat step / 0.4 s (seq_hotel: 10 frames → 25)."""
    src = tmp_path / "src"
    _copy_scene(ucy_eth_root, src, "ETH/seq_hotel", as_folder="ETH/mystreet")
    out = tmp_path / "out"
    code, _, _ = _run(capsys, "--source", src, "--out", out, "--no-rerun")
    assert code == 0
    meta = json.loads((out / "scenes/mystreet/meta.json").read_text())
    assert meta["fps"] == 25.0
    assert (out / "tracks/mystreet.csv").read_bytes() == \
        (extracted_build / "tracks/hotel.csv").read_bytes()
