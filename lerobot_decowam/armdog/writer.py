"""LeRobotDataset features of the ARMDOG output and creation of per-episode part datasets."""

from __future__ import annotations

import contextlib
from dataclasses import asdict, dataclass
from pathlib import Path

from lerobot.configs.video import DepthEncoderConfig, RGBEncoderConfig
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from .channels import DIM, OBJECT_STATE, OBJECT_STATE_NAMES, STATE_NAMES, state_names  # noqa: F401  (re-exported)
from .video_encoder import EpisodeVideoEncoder

# Optional or auxiliary streams carried as extra features: key -> (stream, dataset, names).
EXTRA_FEATURES: dict[str, tuple[str, str, list[str]]] = {
    "observation.arm.qvel": ("arm", "qvel", [f"arm_{i}" for i in range(6)]),
    "observation.arm.effort": ("arm", "effort", [f"arm_{i}" for i in range(6)]),
    "observation.legs.qpos": ("legs", "qpos", [f"leg_{i}" for i in range(16)]),
    "observation.legs.qvel": ("legs", "qvel", [f"leg_{i}" for i in range(16)]),
    "observation.legs.effort": ("legs", "effort", [f"leg_{i}" for i in range(16)]),
    "observation.imu.orientation": ("imu", "orientation", ["qx", "qy", "qz", "qw"]),
    "observation.imu.angular_velocity": ("imu", "angular_velocity", ["wx", "wy", "wz"]),
    "observation.imu.linear_acceleration": ("imu", "linear_acceleration", ["ax", "ay", "az"]),
    "observation.base.pose": ("base", "pose", ["x", "y", "z", "qx", "qy", "qz", "qw"]),
    "observation.object.position": ("object", "position", ["x", "y", "z"]),
}


@dataclass(frozen=True)
class VideoOptions:
    """Video encoding settings passed to LeRobot's writer (`--vcodec`, `--crf`, `--preset`, `--gop`)."""

    vcodec: str = "libsvtav1"
    crf: int | None = None
    preset: str | int | None = None
    gop: int | None = None
    streaming: bool = True  # encode while frames are produced, in LeRobot's encoder threads
    encoder_threads: int | None = None

    def rgb_encoder(self) -> RGBEncoderConfig:
        kwargs = {"vcodec": self.vcodec}
        for key, value in (("crf", self.crf), ("preset", self.preset), ("g", self.gop)):
            if value is not None:
                kwargs[key] = value
        return RGBEncoderConfig(**kwargs)

    def to_dict(self) -> dict:
        return asdict(self)


def image_key(camera: str) -> str:
    return f"observation.images.{camera}"


def depth_key(camera: str) -> str:
    return f"observation.images.{camera}_depth"


def extra_keys(layout: dict) -> list[str]:
    """Extra feature keys present for a layout (see `RawEpisode.layout`)."""
    optional = set(layout["optional"])
    keys = []
    for key, (stream, _dataset, _) in EXTRA_FEATURES.items():
        if stream == "arm" or stream in optional or (stream == "base" and "base.pose" in optional):
            keys.append(key)
    return keys


def build_features(layout: dict, image_size: tuple[int, int] | None, object_in_state: bool = False) -> dict:
    """LeRobot feature dict for a layout; `image_size` (H, W) overrides every camera's native size."""
    features: dict[str, dict] = {
        "observation.state": {"dtype": "float32", "shape": (DIM,), "names": state_names(object_in_state)},
        "action": {"dtype": "float32", "shape": (DIM,), "names": STATE_NAMES},
    }
    for key in extra_keys(layout):
        names = EXTRA_FEATURES[key][2]
        features[key] = {"dtype": "float32", "shape": (len(names),), "names": names}
    for cam, spec in layout["cameras"].items():
        h, w = image_size or (spec[0], spec[1])
        features[image_key(cam)] = {
            "dtype": "video",
            "shape": (h, w, 3),
            "names": ["height", "width", "channels"],
            "info": {"is_depth_map": False},
        }
        if "depth" in spec:
            features[depth_key(cam)] = {
                "dtype": "video",
                "shape": (h, w, 1),
                "names": ["height", "width", "channels"],
                "info": {"is_depth_map": True},
            }
    return features


def create_part(
    root: Path,
    repo_id: str,
    fps: int,
    features: dict,
    robot_type: str,
    video: VideoOptions,
    episode_frames: int | None = None,
) -> LeRobotDataset:
    """An empty single-episode LeRobotDataset at `root` (which must not exist yet).

    With `video.streaming` the writer's streaming encoder is an `EpisodeVideoEncoder`
    (announced `episode_frames` long), so no frame is dropped and the video statistics
    cost about 100 frames per episode.
    """
    dataset = LeRobotDataset.create(
        repo_id=repo_id,
        fps=fps,
        features=features,
        root=root,
        robot_type=robot_type,
        use_videos=True,
        rgb_encoder=video.rgb_encoder(),
        depth_encoder=DepthEncoderConfig(),
        streaming_encoding=video.streaming,
        encoder_threads=video.encoder_threads,
    )
    writer = dataset.writer
    if video.streaming and getattr(writer, "_streaming_encoder", None) is not None:
        encoder = EpisodeVideoEncoder(fps, writer._rgb_encoder, writer._depth_encoder, video.encoder_threads)
        if episode_frames is not None:
            encoder.expect(episode_frames)
        writer._streaming_encoder = encoder
    return dataset


@contextlib.contextmanager
def plain_table_embedding():
    """Within the block, LeRobot's writer skips `embed_images` on tables that hold no image data.

    `embed_images` maps `embed_table_storage` over the episode row by row, which only rebuilds
    the same table when no feature embeds files (every ARMDOG feature is a number or a video
    reference) but costs a few hundred milliseconds per episode. Tables with embeddable
    features still go through it.
    """
    from datasets.features.features import require_storage_embed
    from lerobot.datasets import dataset_writer

    original = dataset_writer.embed_images

    def embed_images(dataset):
        if any(require_storage_embed(f) for f in dataset.features.values()):
            return original(dataset)
        return dataset

    dataset_writer.embed_images = embed_images
    try:
        yield
    finally:
        dataset_writer.embed_images = original
