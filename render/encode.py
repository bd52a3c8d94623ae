"""Deterministic H.264/MP4 and VP9/WebM encoding (and probing) with imageio-ffmpeg's ffmpeg.

One ffmpeg process per video reads raw yuv420p frames on stdin (drawn in that format by
:mod:`render.arrows`, so ffmpeg converts nothing) and writes both files at once, so each
frame is produced and piped only once.  Determinism: fixed encoder settings, one
encoder thread (x264 and libvpx output depends on the thread count), bitexact muxing and
no metadata, so the same frames give the same bytes on any machine with the same binary.
"""
from __future__ import annotations

import re
import subprocess
import tempfile
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np

from render.arrows import rgb_to_i420

#: H.264 for Safari/Chrome/Edge: yuv420p (the only pixel format every browser decodes),
#: moov atom first (+faststart) so playback starts before the download ends.
H264_ARGS = ("-c:v", "libx264", "-preset", "veryfast", "-crf", "20", "-profile:v", "high",
             "-pix_fmt", "yuv420p", "-threads", "1", "-movflags", "+faststart")
#: VP9 for Firefox/Chromium builds without H.264.  Constant quality.  The content (arrows on
#: flat grey) is easy, so the fast presets lose little: on a 15 s 720×576 clip, x264
#: veryfast / libvpx realtime speed 6 take 1.4 s each against 2.4 s (x264 medium) and 5.0 s
#: (libvpx good, speed 5), for files 0.8× / 1.4× the size.  Speed 6 in libvpx-vp9 is a fixed
#: set of search features (no clock-driven adaptation), so the output stays deterministic.
VP9_ARGS = ("-c:v", "libvpx-vp9", "-b:v", "0", "-crf", "33", "-deadline", "realtime",
            "-cpu-used", "6", "-row-mt", "0", "-tile-columns", "0", "-threads", "1",
            "-pix_fmt", "yuv420p")
#: Strip everything that could differ between runs (encoder version strings, dates, UIDs).
BITEXACT_ARGS = ("-map_metadata", "-1", "-fflags", "+bitexact", "-flags:v", "+bitexact")


def ffmpeg_exe() -> str:
    """Path of the ffmpeg binary bundled with imageio-ffmpeg."""
    import imageio_ffmpeg

    return imageio_ffmpeg.get_ffmpeg_exe()


def rate(fps: float) -> str:
    """ffmpeg frame rate string (exact for 25, 15, 30000/1001, ...)."""
    f = Fraction(float(fps)).limit_denominator(1001)
    return f"{f.numerator}/{f.denominator}"


def encode_command(mp4: Path | None, webm: Path | None, width: int, height: int, fps: float,
                   *, source: list[str] | None = None) -> list[str]:
    """The ffmpeg command line: raw yuv420p on stdin (or ``source`` input args) → MP4 and/or WebM."""
    cmd = [ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-nostdin", "-y"]
    if source is None:
        cmd += ["-f", "rawvideo", "-pix_fmt", "yuv420p", "-s", f"{width}x{height}",
                "-r", rate(fps), "-i", "pipe:0"]
    else:
        cmd += list(source)
    if mp4 is not None:
        cmd += ["-map", "0:v:0", *H264_ARGS, *BITEXACT_ARGS, "-f", "mp4", str(mp4)]
    if webm is not None:
        cmd += ["-map", "0:v:0", *VP9_ARGS, *BITEXACT_ARGS, "-f", "webm", str(webm)]
    if mp4 is None and webm is None:
        raise ValueError("nothing to encode")
    return cmd


class EncodeError(RuntimeError):
    """ffmpeg failed; the message carries its last stderr line."""


class Encoder:
    """Pipe frames into one ffmpeg process that writes ``mp4`` and ``webm``.

    Use as a context manager; on an exception the ffmpeg process is killed (the caller
    owns cleaning up the partial files, normally by writing into a temporary folder).
    """

    def __init__(self, mp4: Path | None, webm: Path | None, width: int, height: int, fps: float):
        if width % 2 or height % 2:
            raise ValueError(f"yuv420p needs an even frame size, got {width}x{height}")
        self.width, self.height = int(width), int(height)
        self.n_frames = 0
        self._log = tempfile.TemporaryFile()
        self._proc = subprocess.Popen(encode_command(mp4, webm, width, height, fps),
                                      stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                      stderr=self._log)

    def write(self, frame: np.ndarray) -> None:
        """Append one RGB (H, W, 3) uint8 frame."""
        if frame.shape != (self.height, self.width, 3) or frame.dtype != np.uint8:
            raise ValueError(f"frame must be uint8 ({self.height}, {self.width}, 3), got "
                             f"{frame.dtype} {frame.shape}")
        self.write_i420(rgb_to_i420(frame))

    def write_i420(self, buf: np.ndarray) -> None:
        """Append one planar yuv420p frame, (H·3/2, W) uint8."""
        if buf.shape != (self.height * 3 // 2, self.width) or buf.dtype != np.uint8:
            raise ValueError(f"yuv420p frame must be uint8 ({self.height * 3 // 2}, "
                             f"{self.width}), got {buf.dtype} {buf.shape}")
        try:
            self._proc.stdin.write(np.ascontiguousarray(buf).data)
        except BrokenPipeError:
            self._fail()
        self.n_frames += 1

    def _fail(self) -> None:
        self._proc.kill()
        self._proc.wait()
        self._log.seek(0)
        lines = self._log.read().decode(errors="replace").strip().splitlines()
        raise EncodeError(f"ffmpeg failed (exit {self._proc.returncode}): "
                          f"{lines[-1] if lines else 'no message'}")

    def close(self) -> None:
        if self._proc.stdin and not self._proc.stdin.closed:
            try:
                self._proc.stdin.close()
            except BrokenPipeError:
                pass
        if self._proc.wait() != 0:
            self._fail()
        self._log.close()

    def __enter__(self) -> "Encoder":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self._proc.kill()
            self._proc.wait()
            self._log.close()


@dataclass(frozen=True)
class Probe:
    """What ``ffmpeg -i`` says about a file's first video stream, plus its packet count."""

    codec: str
    pix_fmt: str
    width: int
    height: int
    fps: float
    n_frames: int
    format: str


_STREAM = re.compile(r"Stream #0:\d+.*?: Video: (\w+).*?, (\w+)(?:\([^)]*\))?, (\d+)x(\d+)"
                     r".*?, ([\d.]+) fps")
_INPUT = re.compile(r"Input #0, ([\w,]+), from")
_FRAME = re.compile(r"frame=\s*(\d+)")


def probe(path: str | Path) -> Probe:
    """Codec, pixel format, size, frame rate and frame count of a video file.

    Parses the stream line of ``ffmpeg -i`` and counts frames by stream-copying to the null
    muxer (every packet of these files is one frame).
    """
    proc = subprocess.run([ffmpeg_exe(), "-hide_banner", "-nostdin", "-i", str(path),
                           "-map", "0:v:0", "-c", "copy", "-f", "null", "-"],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise EncodeError(f"{path}: cannot read: {proc.stderr.strip().splitlines()[-1:]}")
    m = _STREAM.search(proc.stderr)
    fmt = _INPUT.search(proc.stderr)
    frames = _FRAME.findall(proc.stderr)
    if not m or not frames:
        raise EncodeError(f"{path}: unexpected ffmpeg output")
    return Probe(codec=m.group(1), pix_fmt=m.group(2), width=int(m.group(3)),
                 height=int(m.group(4)), fps=float(m.group(5)), n_frames=int(frames[-1]),
                 format=fmt.group(1) if fmt else "")


def decode_frames(path: str | Path, width: int, height: int) -> np.ndarray:
    """Decode a whole video to RGB, shape (N, height, width, 3) uint8."""
    # interpolate chroma like a browser does (ffmpeg's fast yuv→rgb path repeats samples)
    proc = subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-nostdin",
                           "-i", str(path), "-sws_flags", "bilinear+full_chroma_int+accurate_rnd",
                           "-f", "rawvideo", "-pix_fmt", "rgb24", "pipe:1"],
                          capture_output=True)
    if proc.returncode != 0:
        raise EncodeError(f"{path}: cannot decode: {proc.stderr.decode(errors='replace')[-200:]}")
    return np.frombuffer(proc.stdout, dtype=np.uint8).reshape(-1, height, width, 3)
