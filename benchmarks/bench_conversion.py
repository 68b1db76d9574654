#!/usr/bin/env python
"""Conversion throughput against its floor (encoding the same frames alone), and peak memory.

    python benchmarks/bench_conversion.py [--episodes 4] [--seconds 20] [--shape 240x320] [--jpeg]
        [--vcodec libsvtav1] [--encoder-threads default,1] [--workers 1,2] [--long-minutes 10]
    python benchmarks/bench_conversion.py --merge-scaling 8,16,32 --shape 48x64 --vcodec h264 --preset ultrafast

The floor encodes exactly the frames the conversion writes (the aligned 15 Hz frames of the
same episodes) with the same codec, codec options, encoder thread count, pixel format and
timestamps as LeRobot's streaming encoder, through PyAV, with no reading, alignment or
dataset writing; with N processes each encodes its share of the episodes. Each worker count
in `--workers` gets its own floor with as many processes.

`--encoder-threads` lists the per-worker encoder thread counts to measure: `default` leaves
the codec's choice (libsvtav1 then uses every core in each worker, so adding workers mostly
oversubscribes the CPU), a number sets it (`lp` for libsvtav1, `threads` for h264/hevc) for
the floor and the conversion alike. Every figure is measured in the same run, so the ratios
are comparable on any machine; the output is one JSON object.

`--merge-scaling` converts the largest count of short episodes once (as parts) and times the
merge alone of the first N parts for each N; a linear merge keeps the cost per episode flat.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from fractions import Fraction
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import av  # noqa: E402
import numpy as np  # noqa: E402

from lerobot_decowam.armdog.convert import WORK_DIR, ConvertConfig, convert  # noqa: E402
from lerobot_decowam.armdog.episode import RECORD_NAME, EpisodeOptions, align_episode  # noqa: E402
from lerobot_decowam.armdog.frames import FrameReader  # noqa: E402
from lerobot_decowam.armdog.merge import merge_parts  # noqa: E402
from lerobot_decowam.armdog.schema import find_raw_files, read_episode  # noqa: E402
from lerobot_decowam.armdog.synthetic import write_synthetic_corpus, write_synthetic_episode  # noqa: E402
from lerobot_decowam.armdog.writer import VideoOptions  # noqa: E402


def aligned_frames(path: Path, fps: int) -> list[np.ndarray]:
    ep = read_episode(path)
    try:
        _, _, idx, _ = align_episode(ep, EpisodeOptions(repo_id="bench", fps=fps))
        reader = FrameReader(ep.cameras["head"], None)
        return [reader.get(int(i)) for i in idx["head"]]
    finally:
        ep.close()


def encode_only(frames: list[np.ndarray], out: Path, video: VideoOptions, fps: int) -> None:
    """Encode frames to mp4 with the codec settings LeRobot's writer uses for `video`."""
    enc = video.rgb_encoder()
    with av.open(str(out), "w") as container:
        options = enc.get_codec_options(video.encoder_threads, as_strings=True)
        stream = container.add_stream(enc.vcodec, rate=fps, options=options)
        stream.pix_fmt = enc.pix_fmt
        stream.height, stream.width = frames[0].shape[:2]
        stream.time_base = Fraction(1, fps)
        for pts, frame in enumerate(frames):
            video_frame = av.VideoFrame.from_ndarray(frame, format="rgb24")
            video_frame.pts, video_frame.time_base = pts, Fraction(1, fps)
            for packet in stream.encode(video_frame):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)


def _cpu_seconds() -> float:
    """CPU time of this process and of its reaped children so far."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def floor_seconds(
    frames: dict[Path, list[np.ndarray]], video: VideoOptions, fps: int, processes: int, tmp: Path
) -> tuple[float, float]:
    """Encode-only (wall, CPU) seconds for all episodes split over `processes` (frames decoded beforehand)."""
    paths = list(frames)
    if processes == 1:
        cpu, start = _cpu_seconds(), time.perf_counter()
        for i, p in enumerate(paths):
            encode_only(frames[p], tmp / f"floor_{i}.mp4", video, fps)
        return time.perf_counter() - start, _cpu_seconds() - cpu
    import multiprocessing as mp

    global _FRAMES
    _FRAMES = frames
    chunks = [paths[i::processes] for i in range(processes)]
    with mp.get_context("fork").Pool(processes) as pool:  # fork: children inherit the decoded frames
        start = time.perf_counter()
        cpus = pool.map(_encode_frames_job, [([str(p) for p in c], str(tmp), video.to_dict(), fps) for c in chunks])
        return time.perf_counter() - start, sum(cpus)


_FRAMES: dict = {}


def _encode_frames_job(args) -> float:
    """Encode a share of the episodes in a pool process; returns the CPU seconds it took."""
    paths, out_dir, video, fps = args
    own = resource.getrusage(resource.RUSAGE_SELF)
    for p in paths:
        encode_only(
            _FRAMES[Path(p)],
            Path(out_dir) / f"floor_{Path(p).stem}_{Path(p).parent.name}.mp4",
            VideoOptions(**video),
            fps,
        )
    end = resource.getrusage(resource.RUSAGE_SELF)
    return end.ru_utime + end.ru_stime - own.ru_utime - own.ru_stime


def conversion_seconds(raw: Path, out: Path, video: VideoOptions, workers: int) -> tuple[float, float, int]:
    """(wall, CPU, frames) of one whole conversion run (scan, episodes, merge)."""
    if out.exists():
        shutil.rmtree(out)
    cpu, start = _cpu_seconds(), time.perf_counter()
    summary = convert(
        ConvertConfig(
            raw_root=raw, output_root=out, repo_id="bench/armdog", workers=workers, video=video, text_encoder="none"
        )
    )
    return time.perf_counter() - start, _cpu_seconds() - cpu, summary.frames


def peak_memory(tmp: Path, minutes: float, shape: tuple[int, int], video: VideoOptions) -> dict:
    """Peak RSS of a separate process converting one long JPEG episode."""
    raw = tmp / "long_raw"
    path = raw / "long" / "episode.hdf5"
    write_synthetic_episode(path, seconds=minutes * 60, camera_shape=shape, jpeg=True, seed=7)
    code = (
        "import sys, resource; sys.path.insert(0, %r)\n"
        "from pathlib import Path\n"
        "from lerobot_decowam.armdog.convert import ConvertConfig, convert\n"
        "from lerobot_decowam.armdog.writer import VideoOptions\n"
        "s = convert(ConvertConfig(raw_root=Path(%r), output_root=Path(%r), repo_id='bench/long',"
        " video=VideoOptions(**%r), text_encoder='none'))\n"
        "print(s.frames, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\n"
    ) % (str(ROOT), str(raw), str(tmp / "long_out"), video.to_dict())
    start = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    frames, rss_kb = (int(v) for v in res.stdout.strip().splitlines()[-1].split())
    return {
        "minutes": minutes,
        "frames": frames,
        "raw_file_mb": round(path.stat().st_size / 2**20, 1),
        "peak_rss_mb": round(rss_kb / 1024, 1),
        "seconds": round(time.perf_counter() - start, 1),
    }


def merge_scaling(tmp: Path, sizes: list[int], seconds: float, shape: tuple[int, int], video: VideoOptions) -> dict:
    """Wall time of the merge alone (`merge_parts`) for the first N of the same converted parts, per N."""
    raw = tmp / "merge_raw"
    for i in range(max(sizes)):
        write_synthetic_episode(raw / "merge" / f"ep{i:04d}.hdf5", seconds=seconds, camera_shape=shape, seed=i)
    parts_root = tmp / "merge_parts"
    base = ConvertConfig(
        raw_root=raw, output_root=parts_root, repo_id="bench/merge", workers=2, video=video, text_encoder="none"
    )
    convert(replace(base, shard=(0, 1)))  # one shard of one: parts only, no merge
    work = parts_root / WORK_DIR
    parts = sorted((json.loads(p.read_text())["source"], p.parent) for p in (work / "parts").glob(f"*/{RECORD_NAME}"))
    result = {}
    for n in sizes:
        src = tmp / f"merge_src_{n}" / WORK_DIR
        (src / "parts").mkdir(parents=True)
        (src / "inputs").mkdir()
        shutil.copy(work / "run.json", src / "run.json")
        (src / "inputs" / "all.json").write_text(json.dumps([source for source, _ in parts[:n]]))
        for _, part in parts[:n]:
            (src / "parts" / part.name).symlink_to(part, target_is_directory=True)
        out = tmp / f"merge_out_{n}"
        start = time.perf_counter()
        merge_parts([src.parent], replace(base, output_root=out, keep_parts=True))
        elapsed = time.perf_counter() - start
        files = sorted(p.relative_to(out).as_posix() for p in (out / "data").rglob("*.parquet"))
        videos = sorted(p.relative_to(out).as_posix() for p in (out / "videos").rglob("*.mp4"))
        result[str(n)] = {
            "merge_s": round(elapsed, 2),
            "per_episode_s": round(elapsed / n, 3),
            "data_files": len(files),
            "video_files": len(videos),
        }
        shutil.rmtree(out)
    return result


def measure(raw: Path, tmp: Path, frames: dict, video: VideoOptions, fps: int, workers: list[int]) -> dict:
    """Floor and conversion for each worker count, for one encoder setting.

    `cpu_ratio` (conversion CPU seconds / floor CPU seconds) is the work the pipeline adds to
    encoding, whatever the core count; `cores_used` (CPU / wall) of one worker bounds the
    speedup that more workers can give on this machine: at most cpu_count / cores_used.
    """
    n = sum(len(f) for f in frames.values())
    result: dict = {}
    base_wall = None
    for w in workers:
        floor_wall, floor_cpu = floor_seconds(frames, video, fps, w, tmp)
        conv_wall, conv_cpu, converted = conversion_seconds(raw, tmp / f"out{w}", video, w)
        shutil.rmtree(tmp / f"out{w}")
        assert converted == n, (converted, n)
        base_wall = base_wall or (floor_wall, conv_wall)
        result[f"workers_{w}"] = {
            "floor_fps": round(n / floor_wall, 1),
            "conversion_fps": round(n / conv_wall, 1),
            "ratio_to_floor": round(conv_wall / floor_wall, 3),
            "cpu_ratio": round(conv_cpu / floor_cpu, 3),
            "floor_cores_used": round(floor_cpu / floor_wall, 2),
            "conversion_cores_used": round(conv_cpu / conv_wall, 2),
            "speedup_vs_first": round(base_wall[1] / conv_wall, 3),
            "floor_speedup_vs_first": round(base_wall[0] / floor_wall, 3),
        }
    return result


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=4)
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--shape", default="240x320", help="camera HxW")
    p.add_argument("--vcodec", default="libsvtav1")
    p.add_argument("--preset", default=None)
    p.add_argument(
        "--encoder-threads",
        default="default,1",
        help="comma-separated encoder threads per worker to measure; 'default' leaves the codec's choice",
    )
    p.add_argument("--workers", default="1,2", help="comma-separated worker counts; speedups are against the first")
    p.add_argument("--jpeg", action="store_true", help="store the raw camera frames as JPEG instead of raw uint8")
    p.add_argument("--long-minutes", type=float, default=10.0, help="0 skips the memory measurement")
    p.add_argument(
        "--merge-scaling",
        default="",
        help="comma-separated episode counts (e.g. 8,16,32): time only the merge of that many short parts and exit",
    )
    p.add_argument("--merge-seconds", type=float, default=4.0, help="episode length for --merge-scaling")
    args = p.parse_args()
    shape = tuple(int(v) for v in args.shape.split("x"))
    preset = int(args.preset) if args.preset and args.preset.isdigit() else args.preset
    settings = [None if v.strip() == "default" else int(v) for v in args.encoder_threads.split(",") if v.strip()]
    workers = [int(v) for v in args.workers.split(",") if v.strip()]
    fps = 15
    if args.merge_scaling:
        sizes = [int(v) for v in args.merge_scaling.split(",")]
        video = VideoOptions(vcodec=args.vcodec, preset=preset, encoder_threads=settings[0] if settings else None)
        with tempfile.TemporaryDirectory() as tmp_name:
            merge = merge_scaling(Path(tmp_name), sizes, args.merge_seconds, shape, video)
        setup = {"seconds": args.merge_seconds, "camera_shape": list(shape), "vcodec": args.vcodec, "preset": preset}
        print(json.dumps({"setup": setup, "merge": merge}, indent=1))
        return
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        raw = tmp / "raw"
        write_synthetic_corpus(
            raw, {"bench": ("move the box", args.episodes)}, seconds=args.seconds, camera_shape=shape, jpeg=args.jpeg
        )
        paths = find_raw_files(raw)
        frames = {p: aligned_frames(p, fps) for p in paths}
        warm = tmp / "warmup_raw"  # the first conversion in a process pays one-time imports; keep them out
        write_synthetic_episode(warm / "warm" / "episode.hdf5", seconds=1.0, camera_shape=shape, jpeg=args.jpeg)
        conversion_seconds(warm, tmp / "warmup_out", VideoOptions(vcodec=args.vcodec, preset=preset), 1)
        result = {
            "setup": {
                "episodes": args.episodes,
                "seconds": args.seconds,
                "camera_shape": list(shape),
                "frames": sum(len(f) for f in frames.values()),
                "raw_camera_encoding": "jpeg" if args.jpeg else "raw",
                "vcodec": args.vcodec,
                "preset": preset,
                "cpu_count": os.cpu_count(),
            },
        }
        for threads in settings:
            video = VideoOptions(vcodec=args.vcodec, preset=preset, encoder_threads=threads)
            name = "encoder_threads_default" if threads is None else f"encoder_threads_{threads}"
            result[name] = measure(raw, tmp, frames, video, fps, workers)
        del frames
        if args.long_minutes > 0:
            video = VideoOptions(vcodec=args.vcodec, preset=preset, encoder_threads=settings[0] if settings else None)
            result["long_episode"] = peak_memory(tmp, args.long_minutes, shape, video)
        print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
