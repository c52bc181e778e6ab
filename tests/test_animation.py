"""The animation: the time warp, frames from dense output, GIF/MP4 files, the CLI path."""

import os
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import armnav
from armnav.present import animation
from armnav.cli import commands as cli
from armnav.present.animation import Movie, TimeWarp, choose_warp
from armnav.core.kinematics import joint_positions


@pytest.fixture(scope="module")
def full_run(paper_reach):
    return paper_reach          # the paper example, t = 0..500 (conftest's run, shared)


@pytest.fixture(scope="module")
def short_run():
    return armnav.simulate(armnav.paper_example(t_final=5.0))


def test_warp_is_continuous_monotone_and_inverts():
    w = TimeWarp(t_end=500.0, t_linear=1.5, share=0.3)
    u = np.linspace(0, 1, 2001)
    t = w(u)
    assert t[0] == 0 and t[-1] == pytest.approx(500.0)
    assert np.all(np.diff(t) > 0)
    assert w(0.3) == pytest.approx(1.5)
    np.testing.assert_allclose(w(np.array([0.3 - 1e-12, 0.3 + 1e-12])), 1.5, rtol=1e-9)
    np.testing.assert_allclose(w.inverse(t), u, atol=1e-12)
    # linear before t_linear, logarithmic after: equal steps in u multiply t by one factor
    np.testing.assert_allclose(np.diff(w(np.linspace(0, 0.3, 4))), 0.5)
    ratios = w(np.linspace(0.4, 1, 7))[1:] / w(np.linspace(0.4, 1, 7))[:-1]
    np.testing.assert_allclose(ratios, ratios[0])
    lin = TimeWarp(t_end=4.0)
    assert lin(0.25) == 1.0 and lin.inverse(3.0) == 0.75 and lin.describe() == "time scale: linear"


def test_warp_for_the_paper_example(full_run):
    w = choose_warp(full_run)
    assert w.t_linear == pytest.approx(1.25 * max(full_run.switch_times))   # past the last switch
    assert w.t_end == 500.0 and w.share >= 0.3
    assert w.describe() == f"time scale: linear to t = {w.t_linear:.3g}, logarithmic after"
    assert choose_warp(full_run, t_linear=2.0).t_linear == 2.0
    short = armnav.simulate(armnav.paper_example(t_final=8.0))
    assert choose_warp(short).t_linear is None                              # 8 / 1.5 < 10: linear
    with pytest.raises(armnav.ScenarioError, match="`t_linear`"):
        choose_warp(full_run, t_linear=-1.0)


def test_frames_are_even_in_display_time_and_come_from_dense_output(full_run):
    w = choose_warp(full_run)
    f = animation._Frames(full_run, w, 150)
    np.testing.assert_allclose(w.inverse(f.t), np.linspace(0, 1, 150), atol=1e-12)
    sc = full_run.scenario
    k = 40                                                   # a time between two samples
    assert not np.any(np.isclose(full_run.t, f.t[k], rtol=0, atol=1e-12))
    np.testing.assert_allclose(f.arm[k], joint_positions(np.array(sc.arm.base), np.array(sc.arm.lengths),
                                                        full_run.at([f.t[k]])[0]), atol=1e-12)
    # the mode on each frame follows the switch times
    for t, p in zip(f.t, f.mode):
        assert p == 1 + sum(s <= t for s in full_run.switch_times)
    assert f.mode[0] == 1 and f.mode[-1] == 5


def test_mode_labels(full_run):
    assert animation._mode_label(full_run, 2, 0.4) == "mode 2: heading to LM2"
    assert animation._mode_label(full_run, 5, 2.0) == "mode 5: heading to target"
    assert animation._mode_label(full_run, 5, 400.0) == "mode 5: heading to target (inside its disk)"


@pytest.mark.slow
def test_frozen_background_renders_the_same_pixels(short_run):
    movie = Movie(short_run, choose_warp(short_run), 6, dpi=40)
    before = [movie.render(k) for k in (0, 3, 5)]
    movie.freeze()
    after = [movie.render(k) for k in (0, 3, 5)]
    for a, b in zip(before, after):
        assert a.shape == b.shape
        # the same but where the moving arm and path now pass over labels and spines (~0.7%);
        # a background off by one pixel would change every edge (~10%)
        differ = np.count_nonzero(np.any(a != b, axis=-1))
        shifted = np.count_nonzero(np.any(a[1:] != b[:-1], axis=-1))
        assert differ <= 0.015 * a.shape[0] * a.shape[1] and differ < shifted / 5
    assert np.any(before[0] != before[2])                     # frames differ: something moves


def test_gif_frames_rate_and_atomic_write(tmp_path, short_run):
    out = animation.animate(short_run, tmp_path / "a" / "anim.gif", fps=6, duration=1.5, dpi=40, mp4=False)
    assert out == [tmp_path / "a" / "anim.gif"]
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["anim.gif"]   # no temp file left
    with Image.open(out[0]) as im:
        assert im.size == (240, 272)
        durations = []
        for k in range(im.n_frames):
            im.seek(k)
            durations.append(im.info["duration"])
        assert im.n_frames == 9                                   # the 1 s hold merges into the last frame
    assert sum(durations) == pytest.approx(1000 * (1.5 + animation.HOLD), abs=10)
    assert max(durations[:-1]) - min(durations[:-1]) <= 10   # even rate (GIF counts 1/100 s)


def test_mp4_only_with_ffmpeg(tmp_path, short_run, monkeypatch):
    if animation.mp4_available():
        out = animation.animate(short_run, tmp_path / "m.gif", fps=4, duration=1, dpi=40)
        assert [p.name for p in out] == ["m.gif", "m.mp4"] and out[1].stat().st_size > 0
    monkeypatch.setattr(animation.shutil, "which", lambda name: None)
    out = animation.animate(short_run, tmp_path / "n.gif", fps=4, duration=1, dpi=40)
    assert [p.name for p in out] == ["n.gif"]
    with pytest.raises(armnav.ScenarioError, match="ffmpeg"):
        animation.animate(short_run, tmp_path / "o.gif", fps=4, duration=1, dpi=40, mp4=True)
    assert not (tmp_path / "o.gif").exists()


FAKE_FFMPEG = """#!/bin/sh
# a stand-in for ffmpeg (CI has none): records its arguments and the raw frames on its stdin,
# then writes its output file (the last argument), as ffmpeg would
printf '%s\\n' "$@" > '{log}/args'
cat > '{log}/frames.raw'
for out; do :; done
printf 'MP4 from the fake ffmpeg\\n' > "$out"
"""


@pytest.mark.process   # the fake ffmpeg (a shell script)
def test_mp4_writer_pipes_every_frame_to_ffmpeg(tmp_path, short_run, monkeypatch):
    """The MP4 path without ffmpeg: a fake ffmpeg on the PATH shows what armnav gives it (raw
    RGBA frames of the GIF's size at the GIF's rate, every frame and the held last one, into a
    temporary name beside m.mp4) and that the file it writes becomes m.mp4."""
    bin_dir, log, out_dir = tmp_path / "bin", tmp_path / "log", tmp_path / "out"
    for d in (bin_dir, log, out_dir):
        d.mkdir()
    fake = bin_dir / "ffmpeg"
    fake.write_text(FAKE_FFMPEG.format(log=log))
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}")
    assert animation.mp4_available()
    fps, duration = 4, 1.5
    out = animation.animate(short_run, out_dir / "m.gif", fps=fps, duration=duration, dpi=40)
    assert out == [out_dir / "m.gif", out_dir / "m.mp4"]
    assert sorted(p.name for p in out_dir.iterdir()) == ["m.gif", "m.mp4"]        # no temporary left
    assert (out_dir / "m.mp4").read_text() == "MP4 from the fake ffmpeg\n"
    args = (log / "args").read_text().splitlines()

    def after(flag):
        return args[args.index(flag) + 1]
    assert after("-f") == "rawvideo" and after("-pix_fmt") == "rgba" and after("-i") == "pipe:"
    assert float(after("-framerate")) == fps and after("-vcodec") == "rawvideo"
    assert args[-1] != str(out_dir / "m.mp4") and Path(args[-1]).parent == out_dir   # written beside, then renamed
    assert args[-1].endswith(".mp4") and args[-2] == "-y"
    encode = args[args.index("pipe:"):]                                      # the output's options
    assert encode[encode.index("-vcodec") + 1] == "h264" and encode[encode.index("-pix_fmt") + 1] == "yuv420p"
    with Image.open(out[0]) as gif:
        size = gif.size
        first_gif = np.asarray(gif.convert("RGB")).astype(int)
    w, h = (int(v) for v in after("-s").split("x"))
    assert (w, h) == size
    raw = (log / "frames.raw").read_bytes()
    n_frames, hold = int(round(fps * duration)), int(round(animation.HOLD * fps))
    assert len(raw) == (n_frames + hold) * w * h * 4
    frames = np.frombuffer(raw, np.uint8).reshape(n_frames + hold, h, w, 4)
    assert np.all(frames[:, :, :, 3] == 255)                                   # opaque RGBA
    assert np.all(frames[n_frames - 1:] == frames[-1])                           # the last frame held
    assert np.any(frames[0] != frames[n_frames - 1])                             # the arm moves
    # the first frame is the GIF's first frame (up to the GIF's palette)
    assert np.mean(np.abs(frames[0, :, :, :3].astype(int) - first_gif)) < 3


def test_cli_animate(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(animation.shutil, "which", lambda name: None)        # keep it quick: GIF only
    code = cli.main(["run", "--t-final", "5", "--no-plots", "--animate", "--fps", "4", "--duration", "1",
                     "--out", str(tmp_path)])
    assert code == 1                                          # t = 5 is a timeout
    assert (tmp_path / "animation.gif").exists()
    assert "animation.gif" in capsys.readouterr().out
    with Image.open(tmp_path / "animation.gif") as im:
        assert im.n_frames == 4


@pytest.mark.parametrize("argv, field", [
    (["--animate", "--fps", "0"], "`--fps`"),
    (["--animate", "--duration", "-2"], "`--duration`"),
    (["--animate", "--fps", "nan"], "`--fps`"),
    (["--animate", "--fps", "1", "--duration", "1"], "`--fps` x `--duration`"),
    (["--fps", "10"], "`--fps`"),
    (["--duration", "10"], "`--duration`"),
])
def test_cli_bad_animation_options(tmp_path, capsys, argv, field):
    assert cli.main(["run", "--out", str(tmp_path / "o")] + argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and field in err and err.startswith("armnav: error:")
    assert list(Path(tmp_path).iterdir()) == []
