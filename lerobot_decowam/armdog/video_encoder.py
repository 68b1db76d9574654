"""A blocking per-episode video encoder for LeRobot's writer, with sampled video statistics."""

from __future__ import annotations

import contextlib
import queue
import shutil
import tempfile
import threading
from fractions import Fraction
from pathlib import Path

import av
import numpy as np
from lerobot.datasets.compute_stats import auto_downsample_height_width, get_feature_stats, sample_indices
from lerobot.datasets.depth_utils import quantize_depth


class EpisodeVideoEncoder:
    """Drop-in replacement for LeRobot's `StreamingVideoEncoder` in a part dataset's writer.

    It encodes exactly as LeRobot's streaming encoder does (PyAV, the same codec options,
    pixel format, time base and timestamps, one thread per camera) and differs in two ways
    that matter for conversion, where frames come from disk faster than real time:

    - `feed_frame` blocks while the camera's queue is full; it never drops a frame.
    - The video statistics are LeRobot's recording-time ones (`compute_episode_stats`: about
      100 evenly spaced frames of the episode, downsampled) instead of a running
      5000-bin histogram over every pixel of every frame, which costs as much CPU as the
      encoder itself. `expect(n)` announces the episode length so the sampled frames are
      known in advance.
    """

    def __init__(self, fps: int, rgb_encoder, depth_encoder, encoder_threads: int | None, queue_maxsize: int = 32):
        self.fps = fps
        self._rgb_encoder = rgb_encoder
        self._depth_encoder = depth_encoder
        self._encoder_threads = encoder_threads
        self._queue_maxsize = queue_maxsize
        self._expected: int | None = None
        self._threads: dict[str, _EncoderThread] = {}
        self._samples: dict[str, list[np.ndarray]] = {}
        self._fed: dict[str, int] = {}
        self._sampled: set[int] = set()
        self._episode_active = False

    def expect(self, n_frames: int) -> None:
        self._expected = n_frames
        self._sampled = set(sample_indices(n_frames)) if n_frames > 0 else set()

    def start_episode(self, video_keys: list[str], temp_dir: Path, depth_video_keys: list[str] | None = None) -> None:
        if self._episode_active:
            self.cancel_episode()
        depth_video_keys = depth_video_keys or []
        for key in video_keys:
            path = Path(tempfile.mkdtemp(dir=temp_dir)) / f"{key.replace('/', '_')}_streaming.mp4"
            depth = key in depth_video_keys
            thread = _EncoderThread(
                path,
                self.fps,
                self._depth_encoder if depth else self._rgb_encoder,
                depth,
                self._encoder_threads,
                self._queue_maxsize,
            )
            thread.start()
            self._threads[key] = thread
            self._samples[key] = []
            self._fed[key] = 0
        self._episode_active = True

    def feed_frame(self, video_key: str, image: np.ndarray) -> None:
        if not self._episode_active:
            raise RuntimeError("No active episode. Call start_episode() first.")
        image = np.asarray(image)
        if image.ndim == 3 and image.shape[0] in (1, 3) and image.shape[-1] not in (1, 3):
            image = image.transpose(1, 2, 0)  # CHW -> HWC
        index = self._fed[video_key]
        self._fed[video_key] = index + 1
        if self._expected is None or index in self._sampled:
            chw = auto_downsample_height_width(image.transpose(2, 0, 1))
            self._samples[video_key].append(np.array(chw, dtype=np.uint8 if image.dtype == np.uint8 else image.dtype))
        self._threads[video_key].put(image.copy())

    def _stats(self, key: str) -> dict | None:
        samples = self._samples[key]
        if self._expected is None and samples:  # length not announced: sample like LeRobot afterwards
            samples = [samples[i] for i in sample_indices(len(samples))]
        if self._fed[key] < 2 or not samples:
            return None
        stacked = np.stack(samples)
        if stacked.dtype == np.uint8:
            return uint8_image_stats(stacked)
        return get_feature_stats(stacked, axis=(0, 2, 3), keepdims=False)

    def finish_episode(self) -> dict[str, tuple[Path, dict | None]]:
        if not self._episode_active:
            raise RuntimeError("No active episode to finish.")
        results = {}
        for key, thread in self._threads.items():
            thread.finish()
            results[key] = (thread.path, self._stats(key))
        self._reset()
        return results

    def cancel_episode(self) -> None:
        if not self._episode_active:
            return
        for thread in self._threads.values():
            thread.cancel()
            shutil.rmtree(thread.path.parent, ignore_errors=True)
        self._reset()

    def close(self) -> None:
        self.cancel_episode()

    def _reset(self) -> None:
        self._threads.clear()
        self._samples.clear()
        self._fed.clear()
        self._expected = None
        self._sampled = set()
        self._episode_active = False


QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
QUANTILE_BINS = 5000


def uint8_image_stats(images: np.ndarray) -> dict[str, np.ndarray]:
    """Per-channel statistics of (S, C, H, W) uint8 images in `RunningQuantileStats` form.

    The same quantities as `get_feature_stats(images, axis=(0, 2, 3), keepdims=False)`
    (count = S; quantiles interpolated in a 5000-bin histogram between min and max), computed
    from per-channel value counts instead of sorting every pixel.
    """
    n_img, channels = images.shape[:2]
    values = np.arange(256, dtype=np.float64)
    out = {k: np.empty(channels) for k in ("min", "max", "mean", "std", *(f"q{int(q * 100):02d}" for q in QUANTILES))}
    for c in range(channels):
        counts = np.bincount(images[:, c].ravel(), minlength=256).astype(np.float64)
        total = counts.sum()
        present = np.flatnonzero(counts)
        lo, hi = values[present[0]], values[present[-1]]
        mean = (counts * values).sum() / total
        var = (counts * values**2).sum() / total - mean**2
        edges = np.linspace(lo - 1e-10, hi + 1e-10, QUANTILE_BINS + 1)
        cumsum = np.cumsum(np.histogram(values[present], bins=edges, weights=counts[present])[0])
        out["min"][c], out["max"][c], out["mean"][c], out["std"][c] = lo, hi, mean, np.sqrt(max(var, 0.0))
        for q in QUANTILES:
            out[f"q{int(q * 100):02d}"][c] = _histogram_quantile(cumsum, edges, q * total)
    out["count"] = np.array([n_img])
    return out


def _histogram_quantile(cumsum: np.ndarray, edges: np.ndarray, target: float) -> float:
    """Linear interpolation inside the histogram bin holding `target` (as `RunningQuantileStats`)."""
    idx = int(np.searchsorted(cumsum, target))
    if idx == 0:
        return float(edges[0])
    if idx >= len(cumsum):
        return float(edges[-1])
    before = cumsum[idx - 1]
    in_bin = cumsum[idx] - before
    if in_bin == 0:
        return float(edges[idx])
    return float(edges[idx] + (target - before) / in_bin * (edges[idx + 1] - edges[idx]))


class _EncoderThread(threading.Thread):
    """Encodes one camera's frames into an mp4 the way LeRobot's `_CameraEncoderThread` does."""

    def __init__(self, path: Path, fps: int, encoder, depth: bool, threads: int | None, maxsize: int):
        super().__init__(daemon=True)
        self.path = path
        self.fps = fps
        self.encoder = encoder
        self.depth = depth
        self.threads = threads
        self.queue: queue.Queue = queue.Queue(maxsize=maxsize)
        self.error: BaseException | None = None
        self._cancelled = False

    def put(self, frame: np.ndarray) -> None:
        while True:
            self._raise_if_failed()
            try:
                self.queue.put(frame, timeout=0.5)
                return
            except queue.Full:
                if not self.is_alive():
                    # The thread may have failed while this put was waiting: its error is the news.
                    self._raise_if_failed()
                    raise RuntimeError(f"the video encoder of {self.path.name} stopped") from None

    def finish(self) -> None:
        self.put(None)
        self.join()
        self._raise_if_failed()

    def _raise_if_failed(self) -> None:
        if self.error is not None:
            raise RuntimeError(f"video encoding of {self.path.name} failed: {self.error}") from self.error

    def cancel(self) -> None:
        self._cancelled = True
        with contextlib.suppress(queue.Empty):
            while True:
                self.queue.get_nowait()
        with contextlib.suppress(queue.Full):
            self.queue.put_nowait(None)
        self.join(timeout=30)

    def run(self) -> None:
        container = stream = None
        pts = 0
        try:
            while True:
                try:
                    frame = self.queue.get(timeout=1)
                except queue.Empty:
                    if self._cancelled:
                        break
                    continue
                if frame is None or self._cancelled:
                    break
                if not self.depth and frame.dtype != np.uint8:
                    frame = (frame * 255).astype(np.uint8)
                if container is None:
                    height, width = frame.shape[:2]
                    self.path.parent.mkdir(parents=True, exist_ok=True)
                    container = av.open(str(self.path), "w")
                    stream = container.add_stream(
                        self.encoder.vcodec,
                        self.fps,
                        options=self.encoder.get_codec_options(self.threads, as_strings=True),
                    )
                    stream.pix_fmt = self.encoder.pix_fmt
                    stream.width, stream.height = width, height
                    stream.time_base = Fraction(1, self.fps)
                if self.depth:
                    video_frame = quantize_depth(
                        frame,
                        depth_min=self.encoder.depth_min,
                        depth_max=self.encoder.depth_max,
                        shift=self.encoder.shift,
                        use_log=self.encoder.use_log,
                        video_backend=self.encoder.video_backend,
                    )
                else:
                    video_frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(frame[..., :3]), format="rgb24")
                video_frame.pts = pts
                video_frame.time_base = Fraction(1, self.fps)
                for packet in stream.encode(video_frame):
                    container.mux(packet)
                pts += 1
            if stream is not None and not self._cancelled:
                for packet in stream.encode():
                    container.mux(packet)
        except BaseException as exc:  # surfaced to the producer by put() / finish()
            self.error = exc
        finally:
            if container is not None:
                with contextlib.suppress(Exception):
                    container.close()
