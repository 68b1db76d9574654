"""The inference delay LeRobot's RTC engine gives each chunk of a compiled sampler, warmed or not.

    python benchmarks/compiled_rtc_delays.py --checkpoint CKPT [--cold] [-- LEROBOT_ROLLOUT_ARGS ...]

Runs `lerobot-rollout` in this process with `--policy.compile_sampler=true` and
`--inference.type=rtc` on the arguments after `--`, and prints, for every chunk, the
`inference_delay` the engine passed (the largest chunk latency it has seen, in actions) and the
length of the leftover it continues. `--cold` skips DECOWAM's compilation before the robot loop
(`DecowamPolicy._warm_compiled_sampler`), so the first chunk compiles inside the loop, as it
would without it.
"""

from __future__ import annotations

import argparse
import sys

from lerobot_decowam.modeling_decowam import DecowamPolicy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", required=True, help="a DECOWAM `pretrained_model` folder")
    parser.add_argument("--cold", action="store_true", help="compile inside the robot loop, at the first chunk")
    parser.add_argument("rollout", nargs=argparse.REMAINDER, help="`lerobot-rollout` arguments, after --")
    args = parser.parse_args()
    delays: list[tuple[int, int]] = []
    predict = DecowamPolicy.predict_action_chunk

    def recorded(self, batch, inference_delay=None, prev_chunk_left_over=None, **kwargs):
        leftover = 0 if prev_chunk_left_over is None else int(prev_chunk_left_over.abs().sum(-1).gt(0).sum())
        delays.append((int(inference_delay or 0), leftover))
        return predict(self, batch, inference_delay, prev_chunk_left_over, **kwargs)

    DecowamPolicy.predict_action_chunk = recorded
    if args.cold:
        DecowamPolicy._warm_compiled_sampler = lambda self: None
    from lerobot.scripts.lerobot_rollout import main as rollout

    extra = [arg for arg in args.rollout if arg != "--"]
    sys.argv = ["lerobot-rollout", f"--policy.path={args.checkpoint}", "--policy.compile_sampler=true",
                "--inference.type=rtc", *extra]  # fmt: skip
    rollout()
    print("chunk | inference delay (actions) | leftover continued (actions)")
    for index, (delay, leftover) in enumerate(delays):
        print(f"{index} | {delay} | {leftover}")


if __name__ == "__main__":
    main()
